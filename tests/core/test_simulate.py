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
