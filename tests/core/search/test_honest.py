"""Honest results: a test set no selection sees, the shipped detector is one that was
evaluated, and warnings for what silently weakens a search (SPEC §3, §5)."""

from __future__ import annotations

import numpy as np
import pytest

from core.config import Settings
from core.preparation import PreparedData
from core.recordings import Dataset, Event, Recording
from core.search import JobSpec, run_plan
from core.search.units import evaluation_seeds, evaluation_task
from core.training import split_groups

QUICK = {"seeds": 3}


def plan(dataset: Dataset, **create):
    spec = JobSpec.create("snap", profile="quick", **create)
    data = PreparedData.build(dataset, "snap", spec.settings, spec.seed)
    result, history = run_plan(spec, data)
    return spec, data, result, history


def replaced(dataset: Dataset, change) -> Dataset:
    """The dataset with ``change(recording)`` (a Recording or None) applied to each."""
    return Dataset(tuple(r2 for r in dataset if (r2 := change(r)) is not None), dataset.name)


def with_data(r: Recording, data: np.ndarray, events=None, name=None, group=None) -> Recording:
    return Recording(name or r.name, data, r.channels, r.sample_rate_hz, group or r.group,
                     r.events if events is None else events)


@pytest.fixture(scope="module")
def staged(tiny_snap):
    return plan(tiny_snap, settings=QUICK)


def test_the_split_holds_out_a_quarter_of_the_groups_as_a_test_set(staged, tiny_snap):
    _, data, result, _ = staged
    split = result["split"]
    assert set(split) == {"train", "validation", "test"}
    # 6 groups: round(0.25·6) = 2 test groups, then half of the other 4 validate
    assert [len(split[p]) for p in ("train", "validation", "test")] == [2, 2, 2]
    assert sorted(g for part in split.values() for g in part) == sorted(tiny_snap.groups)
    assert {r.group for r in data.part("test")} == set(split["test"])
    selected = result["selected"]
    assert set(selected["test"]) == {"window", "stream"}
    assert selected["test"]["stream"]["recordings"] == len(data.part("test")) == 4
    assert result["data"]["test"] == [r.name for r in data.part("test")]


def test_split_rule_at_least_one_test_group_from_four_and_none_below():
    groups = [f"g{k}" for k in range(10)]
    for n, expected in ((2, 0), (3, 0), (4, 1), (5, 1), (8, 2), (10, 2)):
        train, validation, test = split_groups(groups[:n], 0.5, 0.25, seed=1)
        assert len(test) == expected, n
        assert not set(train) & set(validation) | set(train) & set(test) | (
            set(validation) & set(test))
        assert len(train) >= 1 and len(validation) >= 1
    assert split_groups(groups[:8], 0.5, 0.0, seed=1)[2] == []
    assert len(split_groups(groups[:4], 0.5, 0.01, seed=1)[2]) == 1  # at least one
    with pytest.raises(ValueError, match="test_fraction"):
        Settings(test_fraction=1.0)


def test_no_test_group_sample_reaches_any_selection(staged, tiny_snap):
    """Perturb every test recording (noise louder than the signal, events moved): every
    stage table, the selection and the validation figures stay the same."""
    _, data, result, _ = staged
    test = {r.name for r in data.part("test")}
    rng = np.random.default_rng(0)

    def perturb(r: Recording) -> Recording:
        if r.name not in test:
            return r
        noise = rng.normal(scale=10 * float(np.abs(r.data).max()), size=r.data.shape)
        return with_data(r, r.data + noise, tuple(Event(e.label, e.index + 7) for e in r.events))

    _, again_data, again, _ = plan(replaced(tiny_snap, perturb), settings=QUICK)
    assert {r.name for r in again_data.part("test")} == test
    assert again["stages"] == result["stages"]
    assert again["split"] == result["split"]
    keep = ("kind", "channels", "npre", "npost", "params", "seed", "validation")
    assert {k: again["selected"][k] for k in keep} == {k: result["selected"][k] for k in keep}
    assert again["selected"]["test"] != result["selected"]["test"]


def test_the_shipped_detector_is_the_median_seed_retrained_identically(staged):
    spec, data, result, _ = staged
    chosen = next(r for r in result["stages"][-1]["rows"] if r["selected"])
    costs = chosen["costs"]
    assert len(costs) == 3
    index = sorted(range(3), key=lambda k: (costs[k], k))[1]
    selected = result["selected"]
    channels = tuple(data.channels.index(c) for c in selected["channels"])
    task = evaluation_task(selected["kind"], channels, selected["npre"], selected["npost"],
                           chosen["params"])
    assert selected["seed"] == evaluation_seeds(spec, task)[index]
    # its own validation cost is the one that seed scored in the search
    assert selected["validation"]["window"]["cost"] == costs[index]


def test_the_rnn_ships_its_median_seed_and_reports_the_ratio_the_data_gave(tiny_snap):
    _, _, result, _ = plan(tiny_snap, procedure="rnn", settings=QUICK,
                              stages={"n_max": 3, "rnn_ratio": 400, "rnn_final_ratio": 500})
    final = next(t for t in result["stages"] if t["name"] == "rnn_final")["rows"][0]
    costs = final["seed_costs"]
    index = sorted(range(3), key=lambda k: (costs[k], k))[1]
    assert final["seed_index"] == index and final["cost"] == costs[index]
    assert result["selected"]["seed"] is not None
    # the shipped RNN's window figures are over the windows its procedure scores (those
    # before each event, K II-B), so they are the chosen seed's row, not a different count
    window = result["selected"]["validation"]["window"]
    assert (window["fp"], window["fn"], window["cost"]) == (final["fp"], final["fn"],
                                                            final["cost"])
    grow = next(t for t in result["stages"] if t["name"] == "rnn_grow")["rows"]
    lower = next(t for t in result["stages"] if t["name"] == "rnn_lower")["rows"]
    assert all(r["effective_ratio"] < 400 for r in grow + lower)
    assert final["effective_ratio"] < 500
    warnings = result["warnings"]
    assert (f"stage rnn_grow: ratio 400 requested, the training data supplied fewer negatives "
            f"in 3 of 3 units (effective ratio {min(r['effective_ratio'] for r in grow):.2f}–"
            f"{max(r['effective_ratio'] for r in grow):.2f})") in warnings
    assert any(w.startswith("stage rnn_lower: ratio 400 requested") and
               f"in {len(lower)} of {len(lower)} units" in w for w in warnings)
    assert (f"final RNN: ratio 500 requested, the training data supplied "
            f"{final['effective_ratio']:.2f} negatives per positive") in warnings


def test_events_at_a_recordings_edge_and_stages_without_positives_are_warned(tiny_snap):
    """Crop the validation recordings so that their event sits 6 samples before the end:
    at n_max = 15 (quick) those events have no window, so the channel stage is scored on
    no positive at all, and the npost sweep wherever npost ≥ 6."""
    spec = JobSpec.create("snap", profile="quick")
    validation = set(split_groups(tiny_snap.groups, 0.5, 0.25, spec.seed)[1])

    def crop(r: Recording) -> Recording:
        if r.group not in validation:
            return r
        (event,) = r.events
        return with_data(r, r.data[: event.index + 6])

    _, data, result, history = plan(replaced(tiny_snap, crop))
    assert {r.group for r in data.validation} == validation
    warnings = result["warnings"]
    n_val = sum(1 for r in tiny_snap if r.group in validation)
    assert n_val == 4
    assert (f"{n_val} of 12 events labelled 'snap' lie within n_max = 15 samples of their "
            f"recording's edge (training 0, validation {n_val}, test 0): the window at npre "
            f"= npost = 15 does not fit around them, so they have no positive window "
            f"there") in warnings
    channels = len(history["channels"])
    assert (f"stage channels: {channels} of {channels} evaluations were scored on zero "
            f"validation positives (npre/npost 15/15)") in warnings
    npost = [int(k.split("|post")[1].split("|")[0]) for k in history["npost"]]
    empty = sum(1 for v in npost if v >= 6)
    assert 0 < empty < len(npost)
    assert (f"stage npost: {empty} of {len(npost)} evaluations were scored on zero "
            f"validation positives (npre/npost 15/6, 15/9, 15/12, 15/15)") in warnings


def test_an_event_less_recording_does_not_flip_the_automatic_modes(tiny_snap):
    first = tiny_snap.recordings[0]
    quiet = with_data(first, first.data[:100], (), name="zz_quiet.csv", group=first.group)
    dataset = Dataset((*tiny_snap.recordings, quiet), tiny_snap.name)
    data = PreparedData.build(dataset, "snap", Settings(), seed=0)
    assert (data.settings.offset, data.settings.replay) == ("baseline", "first")
    # several events in one recording still make a long log
    twice = with_data(first, first.data, (*first.events, Event("snap", 40)), name="zz_two.csv")
    logs = PreparedData.build(Dataset((*tiny_snap.recordings, twice), tiny_snap.name), "snap",
                              Settings(), seed=0)
    assert (logs.settings.offset, logs.settings.replay) == ("window", "continuous")


def test_a_part_with_one_group_and_a_missing_test_set_are_warned(tiny_snap):
    from core.search.caveats import split_warnings

    def groups(n):
        keep = set(tiny_snap.groups[:n])
        return replaced(tiny_snap, lambda r: r if r.group in keep else None)

    three = PreparedData.build(groups(3), "snap", Settings(), seed=0)
    assert three.test is None and three.split()["test"] == []
    warned = split_warnings(three)
    assert sum(w.startswith("no test set: the dataset has 3 groups") for w in warned) == 1
    four = PreparedData.build(groups(4), "snap", Settings(), seed=0)
    split = four.split()
    assert [len(split[p]) for p in ("train", "validation", "test")] == [1, 2, 1]
    assert split_warnings(four) == [
        f"the training part holds a single group ({split['train'][0]}): its figures rest "
        f"on that group alone",
        f"the test part holds a single group ({split['test'][0]}): its figures rest on "
        f"that group alone"]


def test_the_report_shows_validation_beside_test_the_split_and_the_warnings(staged):
    from core.report import job_report

    _, data, result, history = staged
    result = {**result, "warnings": ["3 of 12 events <near> the edge"]}
    page = job_report(result, history["final"]["final"], data)
    assert "<h2" in page and "Validation and test" in page
    assert "<th>validation</th><th>test</th>" in page
    assert "the test groups were used by no selection" in page
    for group in result["split"]["test"]:
        assert group in page
    assert "3 of 12 events &lt;near&gt; the edge" in page  # escaped


def test_the_rnn_counts_its_windows_at_the_jobs_decision_threshold(tiny_snap):
    """A threshold above every score predicts no window positive: no true and no false
    positive in the unit's counts (the RNN once counted at 0 whatever the job said)."""
    from core.search.rnn import run_rnn_unit

    task = {"kind": "rnn", "npre": 2, "npost": 2, "ratio": 5}
    rows = {}
    for threshold in (0.0, 1e9):
        spec = JobSpec.create("snap", procedure="rnn", profile="quick",
                              settings={"seeds": 1, "decision_threshold": threshold})
        data = PreparedData.build(tiny_snap, "snap", spec.settings, spec.seed)
        rows[threshold] = run_rnn_unit(spec, data, task)
    assert rows[1e9]["tp"] == 0 and rows[1e9]["fp"] == 0
    assert rows[1e9]["fn"] == rows[0.0]["tp"] + rows[0.0]["fn"]
    assert rows[0.0]["tp"] + rows[0.0]["fp"] > 0
