"""The RNN search of K II-C as units and reducers.

All channels; positives plus ``ratio`` × as many non-overlapping negatives from before each
event (K II-B). Stage ``rnn_grow`` evaluates npre = npost = 1 … n_max (all at once: each
unit is independent, the reducer picks the first with F1 = 1 on validation, or the best
F1); ``rnn_lower`` lowers npost while F1 holds and keeps the value just above the first
drop; ``final`` trains once more with ``final_ratio`` (K: r = 100) and evaluates.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..classifiers import ElmanRNN
from ..config import DetectorConfig
from ..evaluation import metrics_from_counts
from ..fitting import evaluate_model
from ..preparation import PreparedData
from ..seeding import derive_seeds
from ..training import MiningTrace, PreparedRecordings, count_errors
from ..windows import WindowSet, anchor_labels, window_length
from .final import final_record
from .grids import best
from .spec import JobSpec
from .units import Unit, median_seed

STAGES = ("rnn_grow", "rnn_lower", "final")
History = dict[str, dict[str, dict[str, Any]]]


def sampled_windows(
    prepared: PreparedRecordings,
    channels,
    npre: int,
    npost: int,
    ratio: int | None,
    tolerance: int,
) -> WindowSet:
    """Each event's positive window and up to ``ratio`` non-overlapping negative windows
    from the stretch before it (back to the previous event), evenly spread (K II-B).

    With ``ratio`` None: every window before each event — the validation set on which
    F1 is measured, so that F1 = 1 means no false alarm before any validation event.
    """
    length = window_length(npre, npost)
    parts = []
    for k, (signal, events) in enumerate(zip(prepared.signals, prepared.events, strict=True)):
        X, anchors = prepared.preprocessing.windows(signal, channels, npre, npost)
        if anchors.size == 0 or events.size == 0:
            continue
        labels = anchor_labels(anchors, events, tolerance)
        wanted, previous = [], -np.inf
        for e in np.sort(events):
            wanted.append(int(e))
            # every non-overlapping window before the event, back to the previous event
            # (every window at all when ratio is None: the evaluation set) …
            step = length if ratio is not None else 1
            # (never one within the label tolerance of the event: it would be dropped
            # below, and with ratio 1 and a short window the event would get no negative)
            back = [a for a in range(int(e) - step, int(anchors[0]) - 1, -step)
                    if a - npre > previous + npost and a < e - tolerance]
            # … of which `ratio`, spread evenly over that stretch (K: "from a couple of
            # seconds before the transient until the positive data point")
            if ratio is not None and len(back) > ratio:
                back = [back[i] for i in np.linspace(0, len(back) - 1, ratio).round().astype(int)]
            wanted.extend(back)
            previous = e
        rows = np.searchsorted(anchors, wanted)
        ok = (rows < anchors.size) & (anchors[np.minimum(rows, anchors.size - 1)] == wanted)
        rows = rows[ok]
        rows = rows[labels[rows] != 0]  # never a negative within the label tolerance
        parts.append(WindowSet(X[rows], labels[rows], np.full(rows.size, k), anchors[rows]))
    return WindowSet.concatenate(parts, len(channels) * length)


def _all_channels(data: PreparedData) -> tuple[int, ...]:
    return tuple(range(len(data.channels)))


def _task(npre: int, npost: int, ratio: int) -> dict[str, Any]:
    return {"kind": "rnn", "npre": int(npre), "npost": int(npost), "ratio": int(ratio)}


def _unit(stage: str, task: dict) -> Unit:
    return Unit(stage, f"rnn|pre{task['npre']}|post{task['npost']}|r{task['ratio']}", task)


def _seeds(spec: JobSpec, task: dict) -> list[int]:
    return derive_seeds(spec.seed, spec.settings.seeds, "rnn", task["npre"], task["npost"],
                        task["ratio"])


def _fits(spec: JobSpec, data: PreparedData, task: dict):
    """One RNN per seed of the job (K trains once; seeds make F1 = 1 a firmer criterion),
    each with its validation counts at the job's ``decision_threshold`` (the threshold the
    shipped detector fires at). Seeds derive from the job seed and the task."""
    settings, channels = data.settings, _all_channels(data)
    train = sampled_windows(data.prepared("train"), channels, task["npre"], task["npost"],
                            task["ratio"], settings.label_tolerance)
    validation = sampled_windows(data.prepared("validation"), channels, task["npre"],
                                 task["npost"], None, settings.label_tolerance)
    for seed in _seeds(spec, task):
        model = ElmanRNN(n_channels=len(channels), cost_fp=settings.cost_fp,
                         cost_fn=settings.cost_fn, random_state=seed).fit(train.X, train.y)
        yield model, train, count_errors(validation.y, model.decision_function(validation.X),
                                         settings.decision_threshold)


def _metrics(tp: int, fp: int, fn: int, tn: int, settings) -> dict[str, Any]:
    """K Table I's columns (precision, recall, F1 by K eq. 7) from summed counts."""
    return metrics_from_counts(tp, fp, fn, tn, cost_fp=settings.cost_fp,
                               cost_fn=settings.cost_fn)


def run_rnn_unit(spec: JobSpec, data: PreparedData, task: dict) -> dict[str, Any]:
    """Train on the training recordings' sampled windows and score every validation window
    before each event (TP, TN, FP, FN, precision, recall, F1 — K Table I), counts summed
    over the job's seeds: F1 = 1 means every seed classified every window right."""
    fits = [(train, counts) for _, train, counts in _fits(spec, data, task)]
    totals = np.sum([counts for _, counts in fits], axis=0, dtype=np.int64)
    return {**_metrics(*(int(v) for v in totals), data.settings),
            "effective_ratio": effective_ratio(fits[0][0])}


def effective_ratio(train: WindowSet) -> float | None:
    """Negatives per positive in the training windows: ``ratio`` unless the stretches
    before the events are too short to hold that many non-overlapping windows."""
    n_pos = int(np.count_nonzero(train.y > 0))
    return round((train.y.size - n_pos) / n_pos, 3) if n_pos else None


def grow_units(spec: JobSpec) -> tuple[Unit, ...]:
    return tuple(_unit("rnn_grow", _task(n, n, spec.stages.rnn_ratio))
                 for n in range(1, spec.stages.n_max + 1))


def grown(spec: JobSpec, history: History) -> tuple[int, float]:
    """The first n with F1 = 1, else the n of the best F1 (ties to the smaller n)."""
    records = history["rnn_grow"]
    f1 = {u.task["npre"]: records[u.key]["f1"] for u in grow_units(spec)}
    perfect = [n for n in sorted(f1) if f1[n] >= 1.0]
    n = perfect[0] if perfect else best(f1, lambda n: -f1[n], tie=lambda n: n)
    return n, f1[n]


def lower_units(spec: JobSpec, history: History) -> tuple[Unit, ...]:
    n, _ = grown(spec, history)
    return tuple(_unit("rnn_lower", _task(n, v, spec.stages.rnn_ratio)) for v in range(n))


def lowered(spec: JobSpec, history: History) -> tuple[int, int]:
    """(npre, npost): npost lowered one step at a time while F1 holds (K II-C)."""
    n, target = grown(spec, history)
    records = history["rnn_lower"]
    npost = n
    for v in range(n - 1, -1, -1):
        if records[_unit("rnn_lower", _task(n, v, spec.stages.rnn_ratio)).key]["f1"] < target:
            break
        npost = v
    return n, npost


def final_unit(spec: JobSpec, history: History) -> Unit:
    npre, npost = lowered(spec, history)
    return Unit("final", "final", _task(npre, npost, spec.stages.rnn_final_ratio))


def run_rnn_final(spec: JobSpec, data: PreparedData, task: dict) -> dict[str, Any]:
    """Train with ``final_ratio`` (one model per seed) and ship the model whose validation
    cost is the median of the seeds' (not the luckiest seed: its figures would flatter
    it), evaluated like every selected detector (SPEC §3)."""
    fits = list(_fits(spec, data, task))
    rows = [_metrics(*counts, data.settings) for _, _, counts in fits]
    index = median_seed([row["cost"] for row in rows])
    model, train, _ = fits[index]
    config = DetectorConfig("rnn", data.channels, task["npre"], task["npost"])

    def scored(part: str) -> WindowSet:  # the windows run_rnn_unit scores: before each event
        return sampled_windows(data.prepared(part), _all_channels(data), task["npre"],
                               task["npost"], None, data.settings.label_tolerance)

    result = evaluate_model(data, config, model, MiningTrace(1, train.n_windows),
                            scored("validation"),
                            scored("test") if data.test is not None else None)
    result.seed = _seeds(spec, task)[index]
    k_row = {**rows[index], "effective_ratio": effective_ratio(train), "seed_index": index,
             "seed_costs": [r["cost"] for r in rows]}
    return final_record(result, None, {"rnn_final": {**task, **k_row}})


def tables(spec: JobSpec, history: History) -> list[dict[str, Any]]:
    """K Table I: the grow rows, the lowering rows and the final row."""
    out = []
    for stage, title in (("rnn_grow", "npre = npost grown until F1 = 1 (K II-C)"),
                         ("rnn_lower", "npost lowered while F1 holds (K II-C)")):
        units = grow_units(spec) if stage == "rnn_grow" else lower_units(spec, history)
        rows = [{**u.task, **history[stage][u.key]} for u in units]
        out.append({"name": stage, "title": title, "rows": rows})
    final = history["final"]["final"]["rnn_final"]
    out.append({"name": "rnn_final", "title": "final model (K II-C, ratio r)", "rows": [final]})
    return out


