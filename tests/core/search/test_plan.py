"""The plans of both procedures: structure, determinism, and executor independence."""

import json
import random

import pytest

from core.preparation import PreparedData
from core.search import JobSpec, first_stage, next_stage, run_plan, run_unit, stage_names
from core.search.staged import subsets

PAPER_FAST = {"seeds": 1, "mining_iterations": 2}  # the paper's structure, fewer trainings


@pytest.fixture(scope="module")
def paper_run(tiny_snap):
    spec = JobSpec.create("snap", profile="paper", settings=PAPER_FAST)
    data = PreparedData.build(tiny_snap, "snap", spec.settings, spec.seed)
    stages = []

    def record(stage, done, total):
        stages.append((stage, total))

    result, history = run_plan(spec, data, progress=record)
    return spec, data, result, history, stages


def test_the_paper_plan_runs_every_stage_over_every_subset(paper_run):
    spec, _, result, history, stages = paper_run
    assert [s for s, _ in stages] == list(stage_names(spec)) == [
        "channels", "npost", "npre", "svm_coarse", "svm_refine", "final"]
    # every non-empty subset of the 3 channels, for LS and AdaBoost, at npre = npost = 30
    assert len(subsets(3)) == 7 and len(subsets(6)) == 63 and len(subsets(7)) == 127
    assert len(history["channels"]) == 2 * 7
    assert all("pre30|post30" in k for k in history["channels"])
    tables = {t["name"]: t["rows"] for t in result["stages"]}
    assert len(tables["channels"]) == 3 * 7  # ls, boost, ls+boost × subsets
    kept = [r for r in tables["channels"] if r["best"]]
    assert sorted((r["initial"], r["n_channels"]) for r in kept) == sorted(
        (i, n) for i in ("ls", "boost", "ls+boost") for n in (1, 2, 3))
    # npost and npre sweep 0..30 in steps of one for each of the 9 kept configurations
    for stage in ("npost", "npre"):
        rows = tables[stage]
        assert len(rows) == 9 * 31
        assert sorted({r[stage] for r in rows}) == list(range(31))
        assert sum(r["best"] for r in rows) == 9
    assert all(r["npre"] == 30 for r in tables["npost"])
    # SVM grids: the paper's coarse grids, then refined points around the best
    svm = tables["svm"]
    primal_coarse = {r["P"] for r in svm if r["kind"] == "primal_svm" and r["grid"] == "coarse"}
    assert primal_coarse == {1e-3, 1e-2, 1e-1, 1.0, 1e1, 1e2, 1e3}
    assert any(r["grid"] == "refined" for r in svm if r["kind"] == "dual_svm")
    assert sum(r["best"] for r in svm) == 9 * 2
    selected = [r for r in tables["selection"] if r["selected"]]
    assert len(selected) == 1
    chosen = result["selected"]
    assert (chosen["kind"], chosen["channels"], chosen["npre"], chosen["npost"]) == (
        selected[0]["kind"], selected[0]["channels"], selected[0]["npre"],
        selected[0]["npost"])
    assert set(chosen["validation"]) == {"window", "stream"}


def test_units_give_the_same_record_whatever_the_order(paper_run, tiny_snap):
    spec, data, _, history, _ = paper_run
    stage = first_stage(spec, data)
    units = list(stage.units[:6])
    random.Random(7).shuffle(units)
    again = PreparedData.build(tiny_snap, "snap", spec.settings, spec.seed)
    for unit in units:
        assert run_unit(spec, again, unit) == history["channels"][unit.key]
    # and the next stage follows from the records alone
    shuffled = {k: history["channels"][k] for k in reversed(history["channels"])}
    assert next_stage(spec, data, {"channels": shuffled}) == next_stage(
        spec, data, {"channels": history["channels"]})


def test_the_result_is_json_and_deterministic(tiny_snap):
    spec = JobSpec.create("snap", profile="quick", seed=5)
    data = PreparedData.build(tiny_snap, "snap", spec.settings, spec.seed)
    first, _ = run_plan(spec, data)
    second, _ = run_plan(spec, PreparedData.build(tiny_snap, "snap", spec.settings, 5))
    assert json.dumps(first, sort_keys=True) == json.dumps(second, sort_keys=True)
    assert first["spec"]["profile"] == "quick" and first["data"]["digest"] == data.digest


def test_the_rnn_plan_grows_then_lowers(tiny_snap):
    spec = JobSpec.create("snap", procedure="rnn", profile="quick",
                          stages={"n_max": 4, "rnn_ratio": 5, "rnn_final_ratio": 8})
    data = PreparedData.build(tiny_snap, "snap", spec.settings, spec.seed)
    result, history = run_plan(spec, data)
    assert list(history) == ["rnn_grow", "rnn_lower", "final"]
    assert len(history["rnn_grow"]) == 4
    tables = {t["name"]: t["rows"] for t in result["stages"]}
    grow = tables["rnn_grow"]
    assert [r["npre"] for r in grow] == [1, 2, 3, 4] and all(r["ratio"] == 5 for r in grow)
    chosen = result["selected"]
    assert chosen["kind"] == "rnn" and chosen["channels"] == list(tiny_snap.channels)
    lower = tables["rnn_lower"]
    assert all(r["npre"] == chosen["npre"] for r in lower)
    assert chosen["npost"] <= chosen["npre"]
    assert tables["rnn_final"][0]["ratio"] == 8
    assert {"tp", "tn", "fp", "fn", "precision", "recall", "f1"} <= set(grow[0])


def test_the_unit_count_from_the_spec_bounds_every_stage_of_a_run(paper_run):
    from core.search import max_units
    from core.search.count import channel_stage_units

    spec, data, _, _, stages = paper_run
    totals = dict(stages)
    assert totals["channels"] == channel_stage_units(3, spec.stages.max_channels) == 2 * 7
    assert sum(totals.values()) <= max_units(spec, len(data.channels))
