"""The report's tables: S Tables I–II, K Table I, the selection, the job and its summary."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ._common import (
    INITIAL_ORDER,
    Row,
    as_float,
    best_rows,
    channels_of,
    group_rows,
    initial_name,
    kind_name,
)
from ._html import details, key_values, table
from ._svm_figures import svm_config_key

RNN_STAGES = ("rnn_grow", "rnn_lower", "rnn_final")


def _initial_rank(initial: Any) -> int:
    return INITIAL_ORDER.index(initial) if initial in INITIAL_ORDER else len(INITIAL_ORDER)


def _config(row: Row) -> tuple:
    return (str(row.get("initial")), channels_of(row))


def _by_config(rows: Sequence[Row], score: str, reduce_by=_config) -> dict[tuple, Row]:
    """The kept row of each configuration (initial, channels), by the stage's ``best``
    flags or else the lowest ``score`` per ``reduce_by`` group."""
    return {_config(r): r for r in best_rows(rows, reduce_by, score)}


def table_one(channels: Sequence[Row], npost: Sequence[Row], npre: Sequence[Row]) -> str | None:
    """S Table I: per initial training and number of channels, the chosen channels (stage 1),
    npost (stage 2, by J1) and npre (stage 3, by J2), with the costs that chose them."""
    subsets = _by_config(channels, "cost", lambda r: (
        str(r.get("initial")), int(r.get("n_channels") or len(channels_of(r)))))
    posts, pres = _by_config(npost, "j1"), _by_config(npre, "j2")
    keys = list(dict.fromkeys([*subsets, *posts, *pres]))
    if not keys:
        return None
    keys.sort(key=lambda k: (_initial_rank(k[0]), len(k[1]), k[1]))
    rows = []
    for key in keys:
        sub, post, pre = subsets.get(key, {}), posts.get(key, {}), pres.get(key, {})
        rows.append((initial_name(key[0]), len(key[1]), list(key[1]), sub.get("cost"),
                     post.get("npost", pre.get("npost")), post.get("j1"),
                     pre.get("npre", post.get("npre")), pre.get("j2"), pre.get("cost")))
    headers = ("initial training", "n_ch", "channels", "J (channels)", "npost", "J1",
               "npre", "J2", "J (final window)")
    return table(headers, rows, caption="S Table I: the result of the initial training.")


def _svm_best(rows: Sequence[Row]) -> list[Row]:
    return best_rows(rows, lambda r: (svm_config_key(r), r.get("kind")), "cost")


def _svm_cells(row: Row) -> tuple:
    return (initial_name(row.get("initial")), kind_name(row.get("kind")),
            int(row.get("n_channels") or len(channels_of(row))), list(channels_of(row)),
            row.get("npre"), row.get("npost"), row.get("P"), row.get("length_scale"),
            row.get("cost"))


SVM_HEADERS = ("initial training", "classifier", "n_ch", "channels", "npre", "npost", "P",
               "l", "average cost")


def table_two(rows: Sequence[Row]) -> str | None:
    """S Table II: per initial training and SVM kind the best grid point over all numbers of
    channels (ties: fewer channels); every configuration's best point folded below."""
    best = _svm_best(rows)
    if not best:
        return None
    def rank(r: Row) -> tuple:
        cost = as_float(r.get("cost"))
        return (float("inf") if cost is None else cost, len(channels_of(r)))
    groups = group_rows(best, lambda r: (str(r.get("initial")), str(r.get("kind"))))
    order = sorted(groups, key=lambda k: (_initial_rank(k[0]), k[1] != "primal_svm", k))
    top = [min(groups[k], key=rank) for k in order]
    everything = sorted(best, key=lambda r: (_initial_rank(r.get("initial")),
                                             str(r.get("kind")), len(channels_of(r))))
    return table(SVM_HEADERS, [_svm_cells(r) for r in top],
                 caption="S Table II: the result of the SVM training.") + details(
        f"Best grid point of each of the {len(everything)} configurations and kinds",
        table(SVM_HEADERS, [_svm_cells(r) for r in everything]))


def rnn_steps(result_stages: Mapping[str, Sequence[Row]]) -> list[tuple[str, Row]]:
    """(stage, row) of the RNN search in the order tried: grow, lower, final (K II-C)."""
    return [(name.removeprefix("rnn_"), row) for name in RNN_STAGES
            for row in result_stages.get(name, ())]


def k_table_one(steps: Sequence[tuple[str, Row]]) -> str | None:
    """K Table I: npre, npost, TP, TN, FP, FN, precision, recall and F1 of every window tried;
    the windows of the final model marked (blue in K) and the final model itself (red)."""
    if not steps:
        return None
    final = {(r.get("npre"), r.get("npost")) for name, r in steps if name == "final"}
    rows, classes = [], []
    for name, r in steps:
        rows.append((name, r.get("npre"), r.get("npost"), r.get("tp"), r.get("tn"), r.get("fp"),
                     r.get("fn"), r.get("precision"), r.get("recall"), r.get("f1"),
                     r.get("ratio"), r.get("effective_ratio")))
        chosen = (r.get("npre"), r.get("npost")) in final
        classes.append("final" if name == "final" else "chosen" if chosen else None)
    headers = ("stage", "npre", "npost", "TP", "TN", "FP", "FN", "P", "R", "F1",
               "negatives ratio", "effective ratio")
    return table(headers, rows, row_classes=classes, caption=(
        "K Table I: RNN performance on the validation recordings for each window tried; "
        "the chosen window is highlighted in blue, the final model (more negatives) in red; "
        "the effective ratio is what the data supplied (less than asked when the stretches "
        "before the events are short)."))


def selection_table(rows: Sequence[Row]) -> str | None:
    """The candidates of the final selection (SPEC §3 stage 5), the selected one marked."""
    if not rows:
        return None
    cells = [(kind_name(r.get("kind")), initial_name(r.get("initial")) if r.get("initial")
              else None, int(r.get("n_channels") or len(channels_of(r))), list(channels_of(r)),
              r.get("npre"), r.get("npost"), r.get("params") or {}, r.get("cost"),
              bool(r.get("selected"))) for r in rows]
    headers = ("classifier", "initial training", "n_ch", "channels", "npre", "npost",
               "parameters", "mean validation cost", "selected")
    return table(headers, cells, row_classes=["selected" if r.get("selected") else None
                                              for r in rows],
                 caption="Candidates of the selection: lowest mean validation cost; ties go "
                         "to the smaller npost, then the smaller model.")


def generic_table(rows: Sequence[Row]) -> str | None:
    """Any stage's rows: one column per key, in the order the keys first appear; the rows
    its reducer kept (``best``, ``selected``) highlighted."""
    if not rows:
        return None
    headers = list(dict.fromkeys(key for row in rows for key in row))
    return table(headers, [[row.get(h) for h in headers] for row in rows],
                 row_classes=["best" if r.get("best") or r.get("selected") else None
                              for r in rows])


LABELS = {
    "fp": "false positives (fp)", "fn": "false negatives (fn)", "cost": "cost J (S eq. 1)",
    "f1": "F1 (K eq. 7)", "false_alarms": "false alarms", "delay_ms_median": "median delay [ms]",
    "delay_ms_max": "largest delay [ms]", "saved_ms_median": "median ms saved",
}


def _labelled(items: Mapping[str, Any]) -> list[tuple[str, Any]]:
    return [(LABELS.get(k, str(k).replace("_", " ")), v) for k, v in items.items()]


def spec_tables(spec: Mapping[str, Any]) -> str | None:
    """The job specification: event, procedure, profile, seed, settings, stage settings."""
    head = [(name, spec.get(name)) for name in ("event", "procedure", "profile", "seed")
            if name in spec]
    head += [(k, v) for k, v in spec.items()
             if k not in ("event", "procedure", "profile", "seed", "settings", "stage_settings")]
    parts = [key_values(head, "Job")] if head else []
    for name, caption in (("settings", "Settings"), ("stage_settings", "Stage settings")):
        if isinstance(spec.get(name), Mapping) and spec[name]:
            parts.append(key_values(spec[name], caption))
    if not parts:
        return None
    return f'<div class="cards">{"".join(f"<div>{p}</div>" for p in parts)}</div>'


def validation_and_test(selected: Mapping[str, Any], what: str, caption: str) -> str | None:
    """One table of the selected detector's ``what`` figures (window or stream) on the
    validation groups beside the test groups (a dash where there is no test set)."""
    validation = (selected.get("validation") or {}).get(what)
    test = (selected.get("test") or {}).get(what) if selected.get("test") else None
    if not validation:
        return None
    rows = [(label, value, (test or {}).get(key, "–"))
            for (label, value), key in zip(_labelled(validation), validation, strict=True)]
    note = ("the test groups were used by no selection" if test
            else "no test set: the figures are validation figures only")
    return table(["", "validation", "test"], rows, caption=f"{caption} ({note})")


def selected_tables(selected: Mapping[str, Any], window_ms: float | None,
                    model: Mapping[str, Any] | None = None) -> str:
    """SPEC §5 ``selected``: the detector, its validation metrics and the baseline; the
    registered model's name and version when there is one."""
    npre, npost = selected.get("npre"), selected.get("npost")
    detector = [("classifier", kind_name(selected.get("kind"))),
                ("initial training", initial_name(selected["initial"])
                 if selected.get("initial") else None),
                ("channels", list(selected.get("channels") or ())),
                ("npre", npre), ("npost", npost), ("window [ms]", window_ms),
                ("parameters", selected.get("params") or {})]
    if model:
        detector += [("model", model.get("name")), ("version", model.get("version"))]
    if selected.get("seed") is not None:
        detector.append(("training seed", selected["seed"]))
    parts = [key_values(detector, "Selected detector")]
    for what, caption in (("window", "Windows"), ("stream", "Stream replay")):
        side = validation_and_test(selected, what, caption)
        if side:
            parts.append(side)
    if selected.get("threshold_baseline"):
        parts.append(key_values(_labelled(selected["threshold_baseline"]),
                                "Threshold baseline (S IV)"))
    return f'<div class="cards">{"".join(f"<div>{p}</div>" for p in parts)}</div>'
