"""The simulator: structure, determinism, physics of the event, threshold lateness, folder I/O."""

from __future__ import annotations

import json
from functools import cache

import numpy as np
import pytest

from core.recordings import write_folder
from core.simulation import simulate

FS = 250.0
BASELINE = 25  # samples, the default offset-removal baseline (SPEC §3)
COMBINATIONS = [("snap", "ft"), ("slide", "ft"), ("snap", "joints"), ("slide", "joints")]
FT = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
JOINTS = tuple(f"tau{j}" for j in range(1, 8))


@cache
def dataset(motion: str, sensor: str, seed: int = 0):
    return simulate(motion, sensor=sensor, seed=seed)


def event(rec) -> int:
    (e,) = rec.events
    return e.index


def offset_removed(rec) -> np.ndarray:
    return rec.data - rec.data[:BASELINE].mean(axis=0)


@pytest.mark.parametrize(("motion", "sensor"), COMBINATIONS)
def test_sixty_recordings_in_twelve_groups_with_one_event_each(motion, sensor):
    ds = dataset(motion, sensor)
    assert len(ds) == 60
    assert ds.groups == tuple(f"part{p:02d}" for p in range(1, 13))
    assert ds.channels == (FT if sensor == "ft" else JOINTS)
    assert ds.sample_rate_hz == FS
    names = [r.name for r in ds]
    assert names == [f"part{p:02d}_rec{r}" for p in range(1, 13) for r in range(1, 6)]
    for rec in ds:
        assert rec.group == rec.name.split("_")[0]
        assert len(rec.events) == 1 and rec.events[0].label == motion
    assert ds.labels == {motion}


def test_other_sizes_and_bad_arguments():
    ds = simulate("slide", parts=3, per_part=2, seed=4)
    assert [r.name for r in ds] == [f"part{p:02d}_rec{r}" for p in (1, 2, 3) for r in (1, 2)]
    assert len(simulate(parts=100, per_part=1).groups[0]) == len("part001")
    bad = ({"motion": "twist"}, {"sensor": "camera"}, {"parts": 0}, {"per_part": 0},
           {"seed": -1}, {"seed": 1.5})
    for kwargs in bad:
        with pytest.raises(ValueError):
            simulate(**kwargs)


@pytest.mark.parametrize(("motion", "sensor"), COMBINATIONS)
def test_same_seed_gives_identical_data_and_another_seed_differs(motion, sensor):
    a, b = dataset(motion, sensor), simulate(motion, sensor=sensor, seed=0)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.data, y.data) and x.events == y.events
    other = dataset(motion, sensor, seed=1)
    assert not any(
        x.data.shape == y.data.shape and np.array_equal(x.data, y.data)
        for x, y in zip(a, other, strict=True)
    )


def test_a_part_is_the_same_whatever_the_dataset_size():
    small = simulate("snap", parts=2, per_part=2)
    full = {r.name: r for r in dataset("snap", "ft")}
    for rec in small:
        assert np.array_equal(rec.data, full[rec.name].data)


@pytest.mark.parametrize(("motion", "sensor"), COMBINATIONS)
def test_at_least_0_3_s_before_and_after_the_event(motion, sensor):
    ds = dataset(motion, sensor)
    for rec in ds:
        e = event(rec)
        assert e / FS >= 0.3, rec.name
        assert (rec.n_samples - 1 - e) / FS >= 0.3, rec.name
    seconds = [r.n_samples / FS for r in ds]
    if sensor == "ft":
        assert 0.5 <= min(seconds) and max(seconds) <= 1.2
    else:  # K: a couple of seconds before the transient
        assert min(event(r) for r in ds) / FS >= 1.5


@pytest.mark.parametrize("motion", ["snap", "slide"])
def test_the_event_is_where_the_force_collapses(motion):
    """At the labelled sample the latch releases / the switch drops: Fz falls by ≥ 30 % of
    its load within 5 samples (20 ms), the largest such fall of the whole approach."""
    for rec in dataset(motion, "ft"):
        e = event(rec)
        fz = offset_removed(rec)[:, FT.index("Fz")]
        drop = fz[e + 1 : e + 6].min() - fz[e - 1]
        assert fz[e - 1] > 2.0, rec.name  # N, loaded just before
        assert drop < -0.3 * fz[e - 1], rec.name
        assert np.diff(fz[e : e + 4]).min() < -0.5, rec.name  # N/sample: a steep fall
        earlier = fz[5 : e - 1] - fz[: e - 6]  # every 5-sample change before the event
        assert earlier.min() > 0.5 * drop, rec.name
    if motion == "snap":  # the snap is the peak of the build-up
        for rec in dataset(motion, "ft"):
            e = event(rec)
            fz = offset_removed(rec)[:, FT.index("Fz")]
            assert fz[e - 1] >= 0.95 * fz[:e].max(), rec.name


def test_the_event_index_is_the_model_release_instant():
    from core.simulation import dataset as sim
    from core.simulation import snap
    from core.simulation.common import sample

    ds = {r.name: r for r in dataset("snap", "ft")}
    for part, run in [(1, 1), (4, 2), (7, 5), (12, 3)]:
        latch = snap.draw_latch(sim._part_rng(0, "snap", part))
        rngs = sim._recording_rngs(0, "snap", "ft", part, run)
        contact = snap.snap_contact(latch, snap.draw_run(rngs[0], "ft"))
        e = sim.event_index(contact)
        assert (e - 1) / FS < contact.event_time <= e / FS
        assert event(ds[f"part{part:02d}_rec{run}"]) == e
        fz = sample(contact.force[:, 2])  # the noise-free contact force
        assert fz[e - 1] == pytest.approx(fz[:e].max(), rel=0.02)
        assert fz[e + 1] < 0.7 * fz[e - 1]


def test_joint_torques_drop_at_the_snap():
    """The joint loaded most by the push gives back ≥ 30 % of its last 0.6 s of build-up
    within 5 samples (20 ms, the arm's own modes are slower than the fixture's)."""
    ds = dataset("snap", "joints")
    build_up = np.array([r.data[event(r) - 1] - r.data[event(r) - 151] for r in ds])
    c = int(np.argmax(np.abs(build_up.mean(axis=0))))
    sign = np.sign(build_up[:, c].mean())
    for rec, loaded in zip(ds, sign * build_up[:, c], strict=True):
        x, e = sign * rec.data[:, c], event(rec)
        assert loaded > 0.5, rec.name  # N·m
        assert x[e + 5] - x[e - 1] < -0.3 * loaded, rec.name


def threshold_delays(ds, polarity: int | None) -> dict[str, np.ndarray]:
    """Per channel, each recording's delay (samples) from the event to the first sample at
    which the offset-removed signal (|x|, or polarity·x) exceeds a threshold set just above
    its maximum before the event over all recordings; inf when it never does."""
    out = {}
    for c, name in enumerate(ds.channels):
        signals = []
        for rec in ds:
            x = offset_removed(rec)[:, c]
            signals.append(np.abs(x) if polarity is None else polarity * x)
        theta = max(v[: event(r)].max() for v, r in zip(signals, ds, strict=True))
        theta += 1e-9 * max(abs(theta), 1.0)
        delays = []
        for v, rec in zip(signals, ds, strict=True):
            above = np.flatnonzero(v > theta)
            delays.append(above[0] - event(rec) if above.size else np.inf)
        out[f"{name}{'' if polarity is None else '+-'[polarity < 0]}"] = np.array(delays)
    return out


def best_threshold(ds, signed: bool) -> tuple[str, np.ndarray]:
    """The best single-channel threshold: fewest misses, then the earliest median."""
    delays = {}
    for polarity in ((1, -1) if signed else (None,)):
        delays.update(threshold_delays(ds, polarity))
    name = min(delays, key=lambda k: (np.isinf(delays[k]).sum(), np.median(delays[k])))
    return name, delays[name]


@pytest.mark.parametrize(("motion", "sensor"), COMBINATIONS)
@pytest.mark.parametrize("signed", [False, True], ids=["abs", "signed"])
def test_a_plain_threshold_fires_clearly_after_the_event(motion, sensor, signed):
    ds = dataset(motion, sensor)
    name, delays = best_threshold(ds, signed)
    assert np.isinf(delays).sum() == 0, name  # it does fire inside every recording
    assert (delays >= 10).mean() >= 0.9, (name, np.sort(delays)[:10])
    assert np.median(delays) >= 15, (name, np.median(delays))  # ≥ 60 ms typically


def test_write_folder_round_trip(tmp_path):
    ds = dataset("snap", "ft")
    write_folder(ds, tmp_path)
    csvs = sorted(p.name for p in tmp_path.glob("*.csv"))
    assert len(csvs) == 60 and csvs == sorted(f"{r.name}.csv" for r in ds)
    labels = json.loads((tmp_path / "labels.json").read_text())
    assert [e["file"] for e in labels] == [f"{r.name}.csv" for r in ds]
    for entry, rec in zip(labels, ds, strict=True):
        assert entry["group"] == rec.group
        assert entry["sample_rate_hz"] == 250
        assert entry["events"] == [{"label": "snap", "index": event(rec)}]
    header = (tmp_path / csvs[0]).read_text().splitlines()[0]
    assert header.replace('"', "").split(",") == ["t", *FT]

    from core.recordings import load_folder

    back = load_folder(tmp_path)
    assert back.channels == ds.channels and back.sample_rate_hz == ds.sample_rate_hz
    for a, b in zip(ds, back, strict=True):
        assert b.name.removesuffix(".csv") == a.name and b.group == a.group
        assert b.events == a.events
        np.testing.assert_array_equal(b.data, a.data)


# --- difficulty "hard", long logs, the 13-channel set ------------------------------------

HARD_COMBINATIONS = [*COMBINATIONS, ("snap", "ft+joints")]
# simulate(motion, sensor=sensor, seed=0) computed on main before the hard mode existed (its
# data's sha256 was identical there and here): the sha256 of names, shapes and events, and
# per channel Σx and Σ((k mod 7) − 3)·x over all samples k. The sums are compared to 1e-9 of
# Σ|x| rather than bit for bit, so that another CPU's last-ulp differences in exp/sin (SIMD
# paths) do not fail the test, while any change of the model moves them by far more.
DEFAULT_FINGERPRINT = {
    ("snap", "ft"): ("10ea10736cbc58f5ba9751c084b48bfdfaa7cfe7feadc6a11c7a3fe34282dcbc",
        [8234.95635529, -5369.39461371, 94425.1722518, -208.345818415, 901.484656584,
         33.8734730483],
        [-34.7345211228, 30.4951560407, -502.737973269, 0.985421025229, -28.258381527,
         0.0276856899703]),
    ("snap", "joints"): ("0253774184b7fa4902d835d1484cb7e2d6e92212eefd737f6953c8c954752a49",
        [4547.08107577, -227406.656551, 103680.948578, -74586.6125008, 20189.6575414,
         -12678.8949901, 636.957661694],
        [-22.3055654961, 1248.28772921, -170.869367973, 530.893168726, -71.9156215258,
         47.0936017862, -0.130944221035]),
    ("slide", "ft"): ("df87877cd8f09c79a163c951032caa3901f0f3424a7929373c28aa9b69f4ffc9",
        [29317.0253806, -351.002201092, 47750.2591325, 9.36262710191, 336.915582286, 5.45126266709],
        [74.6213543768, 28.6478951118, 34.1582849247, 0.950226958494, -31.1490234319,
         0.310071621616]),
    ("slide", "joints"): ("c806240851824ea5a5cb9a78ec03c17a10a06b22ace9de0e1edef6923add28df",
        [-19209.9485422, -213316.645433, 55020.0868649, -66401.5871126, 17530.0532516,
         -7004.97761828, 2541.09274735],
        [-1.62323744881, 1244.39151508, -344.022819064, 506.681372519, -79.2573953927,
         71.8154532082, -8.53581480985]),
}


def fingerprint(ds) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
    import hashlib

    h = hashlib.sha256()
    s1 = s2 = a = 0
    for rec in ds:
        events = [(e.label, e.index) for e in rec.events]
        h.update(f"{rec.name}:{rec.data.shape}:{events};".encode())
        w = (np.arange(rec.n_samples) % 7 - 3.0)[:, None]
        s1 = s1 + rec.data.sum(axis=0)
        s2 = s2 + (w * rec.data).sum(axis=0)
        a = a + np.abs(rec.data).sum(axis=0)
    return h.hexdigest(), s1, s2, a


@cache
def hard(motion: str, sensor: str, seed: int = 0, long_log: bool = False, parts: int = 12):
    return simulate(motion, sensor=sensor, seed=seed, difficulty="hard", long_log=long_log,
                    parts=parts)


def digest(ds) -> str:
    import hashlib

    h = hashlib.sha256()
    for rec in ds:
        h.update(rec.name.encode())
        h.update(np.ascontiguousarray(rec.data, dtype="<f8").tobytes())
        for e in rec.events:
            h.update(f"{e.label}:{e.index};".encode())
    return h.hexdigest()


@pytest.mark.parametrize(("motion", "sensor"), COMBINATIONS)
def test_the_default_data_is_unchanged(motion, sensor):
    structure, sums, weighted = DEFAULT_FINGERPRINT[(motion, sensor)]
    got, s1, s2, scale = fingerprint(dataset(motion, sensor))
    assert got == structure
    np.testing.assert_allclose(s1, sums, rtol=0, atol=1e-9 * scale.max())
    np.testing.assert_allclose(s2, weighted, rtol=0, atol=1e-9 * scale.max())
    explicit = simulate(motion, sensor=sensor, seed=0, difficulty="default", long_log=False)
    assert digest(explicit) == digest(dataset(motion, sensor))  # the defaults, bit for bit


@pytest.mark.parametrize(("motion", "sensor"), HARD_COMBINATIONS)
def test_hard_data_is_deterministic_and_differs_from_the_default(motion, sensor):
    a = hard(motion, sensor)
    b = simulate(motion, sensor=sensor, seed=0, difficulty="hard")
    assert digest(a) == digest(b)
    assert digest(hard(motion, sensor, seed=1)) != digest(a)
    assert a.name == f"simulated-{motion}-{sensor}-seed0-hard"
    assert len(a) == 60 and a.groups == tuple(f"part{p:02d}" for p in range(1, 13))
    for rec in a:
        (e,) = rec.events
        assert e.label == motion and 0.3 <= e.index / FS and (rec.n_samples - e.index) / FS >= 0.3


def test_bad_difficulty_is_refused():
    with pytest.raises(ValueError, match="difficulty"):
        simulate(difficulty="extreme")


@pytest.mark.parametrize("motion", ["snap", "slide"])
def test_hard_recordings_have_longer_approaches(motion):
    default = np.median([event(r) for r in dataset(motion, "ft")])
    assert np.median([event(r) for r in hard(motion, "ft")]) >= 1.5 * default


def hard_cycles(motion: str, sensor: str = "ft"):
    """The model's view of each hard recording: (recording, cycle) with the decoy drawn and
    the model instant, computed through the simulator's own steps."""
    from core.simulation import dataset as sim

    protocol = "joints" if sensor == "joints" else "ft"
    out = []
    for p in range(1, 13):
        params, _ = sim.part(motion, 0, p, True)
        for r in range(1, 6):
            (cycle,), _, _ = sim.recording_cycles(motion, params, protocol, 0, p, r, True, False)
            out.append(cycle)
    return list(zip(hard(motion, sensor), out, strict=True))


@pytest.mark.parametrize(("motion", "sensor"), [("snap", "ft"), ("slide", "ft"),
                                                ("snap", "joints")])
def test_a_third_of_hard_recordings_hold_a_decoy_before_the_event(motion, sensor):
    pairs = hard_cycles(motion, sensor)
    decoys = [(rec, c) for rec, c in pairs if c.decoy is not None]
    assert 0.2 <= len(decoys) / len(pairs) <= 0.47
    for rec, c in decoys:
        end = c.decoy.start + c.decoy.build + c.decoy.release
        assert 0.1 <= c.decoy.start and end <= c.model_index / FS - 0.15, rec.name


@pytest.mark.parametrize("motion", ["snap", "slide"])
def test_hard_labels_are_within_two_samples_of_the_model_instant(motion):
    offsets = np.array([event(rec) - c.model_index for rec, c in hard_cycles(motion)])
    assert np.abs(offsets).max() <= 2
    assert len(set(offsets.tolist())) == 5  # every offset in -2..2 occurs
    assert (offsets == 0).mean() < 0.5


def best_step_hits(ds, tol: int = 3) -> int:
    """The hits of the best plain threshold on one channel's sample-to-sample change |Δx|
    (the transient detector with no learning): it fires at the first change ≥ θ; a hit when
    that is within ±``tol`` samples of the label, else (earlier) a false alarm or (none) a
    miss. The best channel and θ over all recordings."""
    best = 0
    for c in range(len(ds.channels)):
        pre, win = [], []
        for rec in ds:
            d, e = np.abs(np.diff(rec.data[:, c])), event(rec)  # d[k]: change into sample k+1
            pre.append(d[: e - tol - 1].max())
            win.append(d[e - tol - 1 : e + tol].max())
        pre, win = np.array(pre), np.array(win)
        best = max(best, max(int(((pre < th) & (th <= win)).sum()) for th in win))
    return best


@pytest.mark.parametrize(("motion", "sensor"), [("snap", "ft"), ("slide", "ft"),
                                                ("snap", "joints")])
def test_hard_data_defeats_a_plain_threshold_that_the_default_data_does_not(motion, sensor):
    """On default data the best step threshold finds nearly every event with no false
    alarm; on hard data decoys, noise and weak parts cost it ≥ 15 % of the events."""
    default = best_step_hits(dataset(motion, sensor))
    assert default >= 0.93 * 60
    assert best_step_hits(hard(motion, sensor)) <= 0.85 * 60


def test_hard_joint_snap_is_a_short_step_of_3_to_21_times_the_noise_on_two_joints():
    """The noise-free joint torques (the simulator's own sensor model without its white
    noise) step within 1–2 samples at the snap; on the two most-stepped joints the step is
    typically 3–21 × the joint's noise."""
    from core.simulation import dataset as sim
    from core.simulation import sensors

    ratios = []
    for p in (1, 4, 7, 10):
        params, arm = sim.part("snap", 0, p, True)
        quiet = sensors.Arm(**{**arm.__dict__, "noise": np.zeros(7), "bias": 0.0, "drift": 0.0})
        for r in (1, 3, 5):
            (c,), contact, rngs = sim.recording_cycles("snap", params, "joints", 0, p, r, True,
                                                       False)
            tau = sensors.joint_reading(contact, rngs[2], quiet)
            e = c.model_index
            step = np.abs(tau[e + 2] - tau[e - 1])  # the release spans samples e, e + 1
            j = int(np.argmax(step))
            assert abs(tau[e + 5, j] - tau[e + 2, j]) < 0.3 * step[j]  # and is over
            ratios.append(np.sort(step / arm.noise)[-2:])
    second, first = np.array(ratios).T
    assert second.min() >= 3.0 and np.percentile(first, 90) <= 21.0
    assert np.median(first) >= 6.0 and first.max() <= 30.0


def test_hard_parts_differ_in_posture_and_gravity():
    from core.simulation import dataset as sim

    gravity = np.array([sim.part("snap", 0, p, True)[1].gravity for p in range(1, 13)])
    assert np.ptp(gravity, axis=0).max() >= 4.0  # N·m between parts on some joint
    means = np.array([rec.data[:25].mean(axis=0) for rec in hard("snap", "joints")])
    assert np.ptp(means, axis=0).max() >= 4.0


def test_ft_plus_joints_holds_the_ft_channels_and_seven_joint_torques():
    for difficulty in ("default", "hard"):
        both = simulate("snap", sensor="ft+joints", difficulty=difficulty, parts=3, per_part=2)
        ft = simulate("snap", sensor="ft", difficulty=difficulty, parts=3, per_part=2)
        assert both.channels == FT + JOINTS
        for a, b in zip(both, ft, strict=True):
            np.testing.assert_array_equal(a.data[:, :6], b.data)
            assert a.events == b.events
            assert np.ptp(a.data[:, 6:], axis=0).max() > 0.5  # N·m: the joints see the push


@pytest.mark.parametrize(("sensor", "difficulty", "low", "high"),
                         [("ft", "default", 10, 12), ("ft", "hard", 4, 8),
                          ("joints", "default", 2, 4)])
def test_long_logs_hold_many_cycles(sensor, difficulty, low, high):
    ds = simulate("snap", sensor=sensor, difficulty=difficulty, long_log=True, parts=2,
                  per_part=3)
    again = simulate("snap", sensor=sensor, difficulty=difficulty, long_log=True, parts=2,
                     per_part=3)
    assert digest(ds) == digest(again) and ds.name.endswith("-longlog")
    for rec in ds:
        idx = [e.index for e in rec.events]
        assert low <= len(idx) <= high, (rec.name, len(idx))
        # at most 10 s; the next cycle (~0.9 s with ft, ~3.3 s with joints) would not fit
        assert (8.0 if sensor == "ft" else 6.0) <= rec.n_samples / FS <= 10.0
        assert idx == sorted(idx) and min(np.diff(idx)) >= 0.5 * FS
        assert idx[0] / FS >= 0.3 and (rec.n_samples - idx[-1]) / FS >= 0.3
        if sensor == "ft" and difficulty == "default":  # the snap: Fz collapses at each label
            fz = rec.data[:, FT.index("Fz")]
            for e in idx:
                assert fz[e + 1 : e + 6].min() - fz[e - 1] < -1.0, (rec.name, e)


def test_a_long_log_dataset_of_180_recordings_holds_about_2000_events():
    """The size issue 16 measured on: 12 parts × 15 logs ≈ 2,000 snap events (counted on
    the first 2 parts: 30 logs)."""
    ds = simulate("snap", parts=2, per_part=15, long_log=True)
    assert 1800 <= 6 * sum(len(r.events) for r in ds) <= 2300
