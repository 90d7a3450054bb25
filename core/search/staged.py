"""The staged search of S III-F as units and reducers.

Stages: ``channels`` (every non-empty channel subset of at most ``max_channels`` channels
at npre = npost = n_max, for LS and AdaBoost: larger subsets could never be kept, so they
are not evaluated; the best subset of each size 1..max_channels per initial training ``ls``,
``boost``, ``ls+boost``), ``npost`` (0..n_max at npre = n_max, by J1 = J + p1·npost², S
eq. 10), ``npre`` (0..n_max at the chosen npost, by J2 = J + p2·npre, S III-F-3),
``svm_coarse`` and ``svm_refine`` (primal SVM over P, dual SVM over (P, l), S III-F-4) and
``final`` (see :mod:`core.search.final`). ``ls+boost`` is an initial training, not a
classifier: its cost is the sum of the LS and AdaBoost costs, seed by seed.

Every reducer is a pure function of the records so far, so the plan can be replayed from
stored records by any executor.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations
from typing import Any

import numpy as np

from ..preparation import PreparedData
from ..training import j1, j2
from .grids import best, refined_grid
from .spec import JobSpec
from .units import Unit, evaluation_key, evaluation_task, evaluation_unit, unique_units

STAGES = ("channels", "npost", "npre", "svm_coarse", "svm_refine", "final")
INITIALS: dict[str, tuple[str, ...]] = {"ls": ("ls",), "boost": ("boost",),
                                        "ls+boost": ("ls", "boost")}
SVMS = ("primal_svm", "dual_svm")
History = dict[str, dict[str, dict[str, Any]]]


@dataclass(frozen=True)
class Candidate:
    """A configuration kept by a reducer: initial training, channels and window geometry."""

    initial: str
    channels: tuple[int, ...]
    npre: int
    npost: int


def subsets(n_channels: int, max_size: int | None = None) -> list[tuple[int, ...]]:
    """Every non-empty channel subset of at most ``max_size`` channels (default: all), by
    size then lexicographically (63 for 6; 56 for 6 with ``max_size`` 4)."""
    largest = n_channels if max_size is None else min(max_size, n_channels)
    return [c for k in range(1, largest + 1) for c in combinations(range(n_channels), k)]


def searched_subsets(spec: JobSpec, n_channels: int) -> list[tuple[int, ...]]:
    """The subsets the channel stage evaluates: sizes 1..max_channels (S III-F-1)."""
    return subsets(n_channels, spec.stages.max_channels)


def config_costs(records: dict[str, dict], initial: str, channels, npre, npost) -> list[float]:
    """Per-seed validation costs of an initial training (summed over LS and AdaBoost)."""
    per_kind = [
        records[evaluation_key(evaluation_task(kind, channels, npre, npost))]["costs"]
        for kind in INITIALS[initial]
    ]
    return [float(sum(c)) for c in zip(*per_kind, strict=True)]


def _mean(costs: list[float]) -> float:
    return float(np.mean(costs))


# -- stage 1: channels ------------------------------------------------------------------
def channel_units(spec: JobSpec, data: PreparedData) -> tuple[Unit, ...]:
    n = spec.stages.n_max
    return unique_units([
        evaluation_unit("channels", evaluation_task(kind, subset, n, n))
        for subset in searched_subsets(spec, len(data.channels))
        for kind in ("ls", "boost")
    ])


def best_subsets(spec: JobSpec, data: PreparedData, history: History) -> list[Candidate]:
    """The best subset of each size 1..max_channels for each initial training (S III-F-1)."""
    n, records = spec.stages.n_max, history["channels"]
    kept = []
    for initial in INITIALS:
        for size in range(1, min(spec.stages.max_channels, len(data.channels)) + 1):
            pool = list(combinations(range(len(data.channels)), size))
            chosen = best(pool, lambda s, i=initial: _mean(config_costs(records, i, s, n, n)),
                          tie=lambda s: s)
            kept.append(Candidate(initial, chosen, n, n))
    return kept


# -- stages 2 and 3: npost then npre ----------------------------------------------------
def sweep_units(stage: str, spec: JobSpec, kept: list[Candidate]) -> tuple[Unit, ...]:
    units = []
    for c in kept:
        for v in spec.stages.sweep:
            npre, npost = (spec.stages.n_max, v) if stage == "npost" else (v, c.npost)
            units += [evaluation_unit(stage, evaluation_task(k, c.channels, npre, npost))
                      for k in INITIALS[c.initial]]
    return unique_units(units)


def chosen_npost(spec: JobSpec, data: PreparedData, history: History) -> list[Candidate]:
    """npost minimising J1 = J + p1·npost² (S eq. 10); ties to the smaller npost."""
    records, n, p1 = history["npost"], spec.stages.n_max, spec.stages.p1
    out = []
    for c in best_subsets(spec, data, history):
        v = best(spec.stages.sweep,
                 lambda v, c=c: j1(_mean(config_costs(records, c.initial, c.channels, n, v)), v,
                                   p1),
                 tie=lambda v: v)
        out.append(Candidate(c.initial, c.channels, n, v))
    return out


def chosen_npre(spec: JobSpec, data: PreparedData, history: History) -> list[Candidate]:
    """npre minimising J2 = J + p2·npre (S III-F-3); ties to the smaller npre."""
    records, p2 = history["npre"], spec.stages.p2
    out = []
    for c in chosen_npost(spec, data, history):
        v = best(spec.stages.sweep,
                 lambda v, c=c: j2(_mean(config_costs(records, c.initial, c.channels, v,
                                                      c.npost)), v, p2),
                 tie=lambda v: v)
        out.append(Candidate(c.initial, c.channels, v, c.npost))
    return out


# -- stage 4: SVM grids -----------------------------------------------------------------
def dimension(c: Candidate) -> int:
    return len(c.channels) * (c.npre + 1 + c.npost)


def svm_params(kind: str, P: float, l_factor: float | None, c: Candidate) -> dict:
    if kind == "primal_svm":
        return {"P": P}
    return {"P": P, "length_scale": float(f"{l_factor * dimension(c):.6g}")}


def coarse_points(spec: JobSpec, kind: str) -> list[tuple[float, float | None]]:
    s = spec.stages
    if kind == "primal_svm":
        return [(P, None) for P in s.primal_P]
    return [(P, f) for P in s.dual_P for f in s.dual_l]


def svm_task(kind, point, c):
    return evaluation_task(kind, c.channels, c.npre, c.npost, svm_params(kind, *point, c))


def svm_coarse_units(spec: JobSpec, kept: list[Candidate]) -> tuple[Unit, ...]:
    return unique_units([
        evaluation_unit("svm_coarse", svm_task(kind, point, c))
        for c in kept
        for kind in SVMS
        for point in coarse_points(spec, kind)
    ])


def _best_point(records, kind, points, c):
    return best(points, lambda p: records[evaluation_key(svm_task(kind, p, c))]["cost"],
                tie=lambda p: (p[0], -(p[1] or 0.0)))


def refine_points(spec: JobSpec, kind: str, chosen: tuple[float, float | None]) -> list:
    s = spec.stages
    if kind == "primal_svm":
        return [(P, None) for P in refined_grid(s.primal_P, chosen[0], s.refine_points)]
    return [(P, f) for P in refined_grid(s.dual_P, chosen[0], s.dual_refine_points)
            for f in refined_grid(s.dual_l, chosen[1], s.dual_refine_points)]


def svm_refine_units(
    spec: JobSpec, kept: list[Candidate], coarse: dict[str, dict]
) -> tuple[Unit, ...]:
    """Refined grid points around each configuration's best coarse point, new ones only."""
    records, units = coarse, []
    for c in kept:
        for kind in SVMS:
            chosen = _best_point(records, kind, coarse_points(spec, kind), c)
            units += [evaluation_unit("svm_refine", svm_task(kind, p, c))
                      for p in refine_points(spec, kind, chosen)]
    done = set(records)
    return unique_units([u for u in units if u.key not in done])


def svm_results(spec: JobSpec, data: PreparedData, history: History) -> list[dict]:
    """Every SVM grid point evaluated, with the best per (configuration, kind) marked."""
    records = {**history["svm_coarse"], **history.get("svm_refine", {})}
    rows = []
    for c in chosen_npre(spec, data, history):
        for kind in SVMS:
            coarse = coarse_points(spec, kind)
            chosen = _best_point(history["svm_coarse"], kind, coarse, c)
            points = list(dict.fromkeys(coarse + refine_points(spec, kind, chosen)))
            winner = _best_point(records, kind, points, c)
            for p in points:
                record = records[evaluation_key(svm_task(kind, p, c))]
                rows.append({"candidate": c, "kind": kind, "point": p,
                             "params": svm_params(kind, *p, c),
                             "grid": "coarse" if p in coarse else "refined",
                             "cost": record["cost"], "costs": record["costs"],
                             "best": p == winner})
    return rows
