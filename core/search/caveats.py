"""The job result's ``warnings`` (SPEC §3): what silently weakens a search, in words.

Each function returns a list of sentences (empty when all is well); all are pure
functions of the prepared data, the spec and the records, so every executor reports the
same warnings.
- events too close to a recording's edge for the largest window, counted per part;
- evaluations scored on zero validation positives, counted per stage;
- an RNN ratio the data cannot supply, with the effective ratio;
- a split with one group in a part, no test set, or a test set without an event.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from ..preparation import PreparedData
from ..windows import anchor_range
from .spec import JobSpec
from .units import Stage

PARTS = (("train", "training"), ("validation", "validation"), ("test", "test"))


def positives(data: PreparedData, part: str, npre: int, npost: int) -> int:
    """Events of the label in ``part`` whose window at (npre, npost) fits its recording:
    the positive windows that part has at that geometry."""
    first_end = data.preprocessing.first_end
    count = 0
    for rec in data.part(part):
        start, stop = anchor_range(rec.n_samples, npre, npost, first_end)
        count += sum(1 for e in rec.event_indices(data.label) if start <= e < stop)
    return count


def edge_events(spec: JobSpec, data: PreparedData) -> list[str]:
    """Events that lose their positive window at npre = npost = n_max (the channel stage
    of S III-F-1, the largest RNN window), per part."""
    n = spec.stages.n_max
    lost = {}
    for part, _ in PARTS:
        events = sum(len(r.event_indices(data.label)) for r in data.part(part))
        lost[part] = (events - positives(data, part, n, n), events)
    total_lost, total = sum(v[0] for v in lost.values()), sum(v[1] for v in lost.values())
    if total_lost == 0:
        return []
    parts = ", ".join(f"{title} {lost[part][0]}" for part, title in PARTS if lost[part][1])
    return [f"{total_lost} of {total} events labelled {data.label!r} lie within n_max = {n} "
            f"samples of their recording's edge ({parts}): the window at npre = npost = {n} "
            f"does not fit around them, so they have no positive window there"]


def zero_positive_stages(data: PreparedData, stages: Iterable[Stage]) -> list[str]:
    """Per stage, the evaluations whose validation windows held no positive: their cost
    counts false alarms only, and any detector that never fires scores best."""
    out = []
    for stage in stages:
        geometries = [(u.task["npre"], u.task["npost"]) for u in stage.units
                      if "npre" in u.task]
        empty = [g for g in geometries if positives(data, "validation", *g) == 0]
        if empty:
            shown = ", ".join(f"{a}/{b}" for a, b in sorted(set(empty)))
            out.append(f"stage {stage.name}: {len(empty)} of {len(geometries)} evaluations "
                       f"were scored on zero validation positives (npre/npost {shown})")
    return out


def rnn_ratios(spec: JobSpec, history: dict[str, dict[str, dict[str, Any]]]) -> list[str]:
    """Units whose training windows hold fewer negatives per positive than requested
    (K II-B's ratio), with the effective ratio."""
    out = []
    for stage, requested in (("rnn_grow", spec.stages.rnn_ratio),
                             ("rnn_lower", spec.stages.rnn_ratio),
                             ("final", spec.stages.rnn_final_ratio)):
        records = [r.get("rnn_final", r) for r in history.get(stage, {}).values()]
        short = [r["effective_ratio"] for r in records
                 if r.get("effective_ratio") is not None and r["effective_ratio"] < requested]
        if not short:
            continue
        if stage == "final":
            out.append(f"final RNN: ratio {requested} requested, the training data supplied "
                       f"{short[0]:.2f} negatives per positive")
        else:
            out.append(f"stage {stage}: ratio {requested} requested, the training data "
                       f"supplied fewer negatives in {len(short)} of {len(records)} units "
                       f"(effective ratio {min(short):.2f}–{max(short):.2f})")
    return out


def split_warnings(data: PreparedData) -> list[str]:
    """A part with a single group, no test set, a test set without an event."""
    split, out = data.split(), []
    for part, title in PARTS:
        if len(split[part]) == 1:
            out.append(f"the {title} part holds a single group ({split[part][0]}): its "
                       f"figures rest on that group alone")
    if not split["test"]:
        out.append(f"no test set: the dataset has {len(data.dataset.groups)} groups (a test "
                   f"set needs at least 4, and test_fraction > 0); the figures are "
                   f"validation figures, measured on the groups the search chose with")
    elif not any(r.event_indices(data.label).size for r in data.part("test")):
        out.append(f"the test groups hold no event labelled {data.label!r}: the test "
                   f"figures count false alarms only")
    return out
