"""The plan of a job: stage after stage of units, each stage built by the previous reducer.

Executors drive it the same way (see :func:`run_plan`): ask :func:`first_stage`, run its
units in any order and anywhere with :func:`run_unit`, store the records by unit key in
``history[stage]``, ask :func:`next_stage`; when it answers None, :func:`assemble` turns
the history into the job result of SPEC §5. Nothing here depends on execution order.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from threadpoolctl import ThreadpoolController

from ..preparation import PreparedData
from . import caveats, rnn, staged
from .final import final_unit_task, run_final, select
from .spec import JobSpec
from .units import Stage, Unit, run_evaluation

History = dict[str, dict[str, dict[str, Any]]]
MapUnits = Callable[[Stage], dict[str, dict[str, Any]]]
Progress = Callable[[str, int, int], None]


def stage_names(spec: JobSpec) -> tuple[str, ...]:
    return staged.STAGES if spec.procedure == "staged" else rnn.STAGES


def _staged_units(name: str, spec: JobSpec, data: PreparedData, history: History):
    if name == "channels":
        return staged.channel_units(spec, data)
    if name == "npost":
        return staged.sweep_units("npost", spec, staged.best_subsets(spec, data, history))
    if name == "npre":
        return staged.sweep_units("npre", spec, staged.chosen_npost(spec, data, history))
    if name == "svm_coarse":
        return staged.svm_coarse_units(spec, staged.chosen_npre(spec, data, history))
    if name == "svm_refine":
        return staged.svm_refine_units(spec, staged.chosen_npre(spec, data, history),
                                       history["svm_coarse"])
    chosen = select(staged_candidates(spec, data, history))
    return (Unit("final", "final", final_unit_task(spec, chosen, data.channels)),)


def _rnn_units(name: str, spec: JobSpec, history: History):
    if name == "rnn_grow":
        return rnn.grow_units(spec)
    if name == "rnn_lower":
        return rnn.lower_units(spec, history)
    return (rnn.final_unit(spec, history),)


def build_stage(name: str, spec: JobSpec, data: PreparedData, history: History) -> Stage:
    units = (_staged_units(name, spec, data, history) if spec.procedure == "staged"
             else _rnn_units(name, spec, history))
    return Stage(name, tuple(units))


def first_stage(spec: JobSpec, data: PreparedData) -> Stage:
    """The job's first stage with units (every procedure's first stage has some)."""
    stage = next_stage(spec, data, {})
    if stage is None:
        raise RuntimeError("the plan has no stage with units")
    return stage


def next_stage(spec: JobSpec, data: PreparedData, history: History) -> Stage | None:
    """The stage with units after the last one in ``history``, or None when the job is
    complete.

    A stage can come out empty (e.g. ``svm_refine`` when the refined grids hold only the
    coarse points already evaluated, with ``refine_points = dual_refine_points = 1``): it
    is complete as soon as it is built, so it is passed over here, and no executor ever
    waits for a record of it.
    """
    names = stage_names(spec)
    done = [n for n in names if n in history]
    position = names.index(done[-1]) + 1 if done else 0
    seen = dict(history)
    for name in names[position:]:
        stage = build_stage(name, spec, data, seen)
        if stage.units:
            return stage
        seen[name] = {}
    return None


_threads = ThreadpoolController()


def run_unit(spec: JobSpec, data: PreparedData, unit: Unit) -> dict[str, Any]:
    """Run one unit; the record is a small JSON-able dict, the same on every run.

    BLAS runs on one thread inside a unit: a multi-threaded BLAS may sum in another order,
    and records must not depend on where (or beside how many others) a unit ran.
    """
    with _threads.limit(limits=1, user_api="blas"):
        return _run_unit(spec, data, unit)


def _run_unit(spec: JobSpec, data: PreparedData, unit: Unit) -> dict[str, Any]:
    if unit.stage == "final":
        if spec.procedure == "rnn":
            return rnn.run_rnn_final(spec, data, unit.task)
        return run_final(data, unit.task)
    if unit.stage in ("rnn_grow", "rnn_lower"):
        return rnn.run_rnn_unit(spec, data, unit.task)
    return run_evaluation(spec, data, unit.task)


def run_plan(
    spec: JobSpec,
    data: PreparedData,
    map_units: MapUnits | None = None,
    progress: Progress | None = None,
) -> tuple[dict[str, Any], History]:
    """Run every stage with ``map_units`` (default: one unit after another, here)."""
    runner = map_units or (lambda stage: {u.key: run_unit(spec, data, u) for u in stage.units})
    history: History = {}
    stage = first_stage(spec, data)
    while stage is not None:
        if progress:
            progress(stage.name, 0, len(stage.units))
        records = runner(stage)
        missing = {u.key for u in stage.units} - set(records)
        if missing:
            raise RuntimeError(f"stage {stage.name} is missing records for {sorted(missing)}")
        history[stage.name] = {k: records[k] for k in sorted(records)}
        stage = next_stage(spec, data, history)
    return assemble(spec, data, history), history


# -- the job result ----------------------------------------------------------------------
def staged_candidates(spec: JobSpec, data: PreparedData, history: History) -> list[dict]:
    """Every detector the staged search can select: each initial training's own classifier
    (LS, AdaBoost) at its chosen geometry, and the best primal and dual SVM of each, with
    the per-seed validation costs whose mean is its ``cost``."""
    out = []
    for c in staged.chosen_npre(spec, data, history):
        if c.initial in ("ls", "boost"):
            costs = staged.config_costs(history["npre"], c.initial, c.channels, c.npre, c.npost)
            out.append({"kind": c.initial, "initial": c.initial, "channels": c.channels,
                        "npre": c.npre, "npost": c.npost, "params": {},
                        "cost": sum(costs) / len(costs), "costs": costs})
    for row in staged.svm_results(spec, data, history):
        if row["best"]:
            c = row["candidate"]
            out.append({"kind": row["kind"], "initial": c.initial, "channels": c.channels,
                        "npre": c.npre, "npost": c.npost, "params": row["params"],
                        "cost": row["cost"], "costs": row["costs"]})
    return out


def _names(data: PreparedData, channels) -> list[str]:
    return [data.channels[i] for i in channels]


def _row(data: PreparedData, c: staged.Candidate, **extra) -> dict[str, Any]:
    return {"initial": c.initial, "channels": _names(data, c.channels),
            "n_channels": len(c.channels), "npre": c.npre, "npost": c.npost, **extra}


def staged_tables(spec: JobSpec, data: PreparedData, history: History) -> list[dict]:
    """Stage tables as in S Fig. 3–4 and Tables I–II (one row per evaluation)."""
    n, s = spec.stages.n_max, spec.stages
    kept = staged.best_subsets(spec, data, history)
    channel_rows = []
    for initial in staged.INITIALS:
        for subset in staged.searched_subsets(spec, len(data.channels)):
            costs = staged.config_costs(history["channels"], initial, subset, n, n)
            c = staged.Candidate(initial, subset, n, n)
            channel_rows.append(_row(data, c, cost=sum(costs) / len(costs), costs=costs,
                                     best=c in kept))
    sweeps = []
    for stage, previous, chosen, measure in (
        ("npost", kept, staged.chosen_npost(spec, data, history), "j1"),
        ("npre", staged.chosen_npost(spec, data, history),
         staged.chosen_npre(spec, data, history), "j2"),
    ):
        rows = []
        for before, after in zip(previous, chosen, strict=True):
            for v in s.sweep:
                c = (staged.Candidate(before.initial, before.channels, n, v) if stage == "npost"
                     else staged.Candidate(before.initial, before.channels, v, before.npost))
                costs = staged.config_costs(history[stage], c.initial, c.channels, c.npre,
                                            c.npost)
                cost = sum(costs) / len(costs)
                penalised = (cost + s.p1 * v * v) if measure == "j1" else (cost + s.p2 * v)
                rows.append(_row(data, c, cost=cost, costs=costs, **{measure: penalised},
                                 best=c == after))
        sweeps.append({"name": stage, "rows": rows})
    svm_rows = [
        _row(data, r["candidate"], kind=r["kind"], P=r["params"]["P"],
             length_scale=r["params"].get("length_scale"), grid=r["grid"], cost=r["cost"],
             costs=r["costs"], best=r["best"])
        for r in staged.svm_results(spec, data, history)
    ]
    candidates = staged_candidates(spec, data, history)
    chosen = select(candidates)
    selection_rows = [{**c, "channels": _names(data, c["channels"]),
                       "n_channels": len(c["channels"]), "selected": c is chosen}
                      for c in candidates]
    return [
        {"name": "channels", "title": "channel subsets at npre = npost = n_max (S III-F-1)",
         "rows": channel_rows},
        {**sweeps[0], "title": "npost sweep, J1 = J + p1·npost² (S eq. 10)"},
        {**sweeps[1], "title": "npre sweep, J2 = J + p2·npre (S III-F-3)"},
        {"name": "svm", "title": "SVM grids, coarse then refined (S III-F-4)",
         "rows": svm_rows},
        {"name": "selection", "title": "candidates and the selected detector (SPEC §3 step 5)",
         "rows": selection_rows},
    ]


def planned_stages(spec: JobSpec, data: PreparedData, history: History) -> list[Stage]:
    """The stages the records in ``history`` answer, rebuilt (a pure function of them)."""
    stages, seen = [], {}
    for name in stage_names(spec):
        if name == "final":
            break
        stages.append(build_stage(name, spec, data, seen))
        seen[name] = history.get(name, {})
    return stages


def job_warnings(spec: JobSpec, data: PreparedData, history: History) -> list[str]:
    """SPEC §3 ``warnings``: what silently weakened this search (:mod:`.caveats`)."""
    return [
        *caveats.split_warnings(data),
        *caveats.edge_events(spec, data),
        *caveats.zero_positive_stages(data, planned_stages(spec, data, history)),
        *(caveats.rnn_ratios(spec, history) if spec.procedure == "rnn" else []),
    ]


def assemble(spec: JobSpec, data: PreparedData, history: History) -> dict[str, Any]:
    """The job result of SPEC §5: ``stages`` tables, ``split``, ``warnings`` and
    ``selected`` (with its validation and test figures)."""
    final = history["final"]["final"]
    tables = (staged_tables(spec, data, history) if spec.procedure == "staged"
              else rnn.tables(spec, history))
    return {
        "spec": spec.to_dict(),
        "data": {"digest": data.digest, "dataset": data.dataset.name,
                 "train": [r.name for r in data.train],
                 "validation": [r.name for r in data.validation],
                 "test": [r.name for r in data.part("test")]},
        "split": data.split(),
        "stages": tables,
        "warnings": job_warnings(spec, data, history),
        "selected": final["selected"],
    }
