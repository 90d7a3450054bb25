"""``render_report``: the job result (SPEC §5) as one self-contained HTML page."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ..config import Settings
from ..evaluation import ThresholdBaseline, horizon_samples
from ..plots import aligned_figure
from ..recordings import Dataset, Recording, RecordingError
from ..runtime import Detector, arming_samples
from ._common import as_float, kind_name, stage, stage_rows
from ._html import details, document, esc, figure, fmt, key_values, paragraph, section
from ._operating_point import threshold_curve_figure
from ._replay import ReplayFacts, ReplayRules, replay_figure
from ._search_figures import channels_figure, rnn_figure, windows_figure
from ._svm_figures import best_configurations, svm_config_key, svm_figure
from ._tables import (
    RNN_STAGES,
    generic_table,
    k_table_one,
    rnn_steps,
    selected_tables,
    selection_table,
    spec_tables,
    table_one,
    table_two,
)

KNOWN_STAGES = ("channels", "npost", "npre", "svm", "selection", *RNN_STAGES)
FULL_TABLE_ROWS = 200  # stages with more rows are shown by their figures and summary tables


def render_report(
    result: Mapping[str, Any],
    *,
    dataset: Dataset,
    train_names: Sequence[str],
    detector: Detector | None = None,
    baseline: ThresholdBaseline | None = None,
    replay_recording: Recording | None = None,
    label: str,
) -> str:
    """The training report of a job result (SPEC §5) as one self-contained HTML document.

    Inline CSS and inline PNG figures (matplotlib Agg), no script and no external resource.
    Sections, each left out when its stage did not run: the selected detector and the job
    specification; the training recordings aligned at the event (S Figs. 2, 5); the channel
    subsets (S Fig. 3); the window sizes (S Fig. 4); S Table I; the SVM grids (the best
    few configurations) with S Table II; the RNN window search with K Table I; the
    selection; any other stage as a plain table; one validation recording (``replay_recording``,
    else the first recording not in ``train_names``) replayed by ``detector`` against
    ``baseline`` (no replay without ``detector``). Every string taken from the data
    (channel, file, group and dataset names, settings, stage titles) is HTML-escaped.
    """
    spec = result.get("spec") or {}
    selected = result.get("selected") or None
    sections: list[tuple[str, str, str]] = []

    def add(anchor: str, title: str, parts: Sequence[str | None]) -> None:
        kept = [p for p in parts if p]
        if kept:
            sections.append((anchor, title, section(anchor, title, kept)))

    add("summary", "Selected detector", [_summary(selected, dataset, result.get("model"))])
    add("split", "Validation and test", [_split(result.get("split"))])
    add("operating-point", "Operating point", [_operating_point(selected, spec)])
    add("warnings", "Warnings", [_warnings(result.get("warnings"))])
    add("job", "Job specification", [spec_tables(spec), _timings(result.get("timings"))])
    add("recordings", "Training recordings (S Figs. 2 and 5)",
        [_aligned(dataset, train_names, label)])
    add("channels", "Channel subsets (S Fig. 3)", _channels_section(result))
    add("windows", "Window sizes (S Fig. 4)", _windows_section(result))
    add("initial", "Initial training (S Table I)", [table_one(
        stage_rows(result, "channels"), stage_rows(result, "npost"), stage_rows(result, "npre"))])
    add("svm", "SVM grid (S III-F-4, Table II)", _svm_section(result))
    add("rnn", "RNN window search (K Sec. II-C, Table I)", _rnn_section(result))
    add("selection", "Selection", [_stage_intro(result, "selection"),
                                   selection_table(stage_rows(result, "selection"))])
    if detector is not None:
        add("replay", "Validation replay", [_replay(result, dataset, train_names, detector,
                                                    baseline, replay_recording, label)])
    for extra in result.get("stages") or ():
        name = str(extra.get("name")) if isinstance(extra, Mapping) else ""
        if name and name not in KNOWN_STAGES:
            add(f"stage-{name}", str(extra.get("title") or name),
                [_full_table(list(extra.get("rows") or ()))])
    title = f"Transient training report: {label}"
    test_groups = (result.get("split") or {}).get("test") or ()
    subtitle = _subtitle(spec, dataset, train_names, test_groups)
    header = f"<header><h1>{esc(title)}</h1>{subtitle}</header>"
    return document(title, header + _headline(selected), sections)


def _split(split: Any) -> str | None:
    """The groups of each part, and what each part is for."""
    if not isinstance(split, Mapping):
        return None
    rows = [(part, ", ".join(map(str, split.get(part) or ())) or "none") for part in
            ("train", "validation", "test")]
    text = ("Every choice of the search (stages, grid refinement, seeds) was made on the "
            "validation groups, so the validation figures are those of the winner of a "
            "contest judged on them: optimistic. The test groups were touched once, by the "
            "detector that ships: its test figures are what to expect on new recordings "
            "like these.")
    if not split.get("test"):
        text += " This job has no test set (too few groups), so only validation figures exist."
    return paragraph(text) + key_values(rows, "Groups of each part")


def _warnings(warnings: Any) -> str | None:
    if not warnings:
        return None
    return "".join(paragraph(f"⚠ {w}", "warning") for w in warnings)


def _subtitle(spec: Mapping[str, Any], dataset: Dataset, train_names: Sequence[str],
              test_groups: Sequence[str] = ()) -> str:
    n_train = sum(1 for r in dataset if r.name in set(train_names))
    n_test = sum(1 for r in dataset if r.group in set(test_groups))
    parts = [f"dataset {dataset.name}", f"{len(dataset)} recordings ({n_train} training, "
             f"{len(dataset) - n_train - n_test} validation, {n_test} test)",
             f"{len(dataset.groups)} groups",
             f"channels {', '.join(dataset.channels)}", f"{dataset.sample_rate_hz:g} Hz"]
    if spec.get("procedure"):
        parts.append(f"procedure {spec['procedure']}, profile {fmt(spec.get('profile'))}")
    return paragraph(" · ".join(parts), "sub")


def _headline(selected: Mapping[str, Any] | None) -> str:
    """One sentence on what the job achieved (S IV: the time saved over the threshold)."""
    if not selected:
        return paragraph("No detector was selected.", "headline")
    stream = (selected.get("validation") or {}).get("stream") or {}
    text = f"Selected: {kind_name(selected.get('kind'))} on {fmt(selected.get('channels'))}"
    text += f", npre = {fmt(selected.get('npre'))}, npost = {fmt(selected.get('npost'))}."
    test = (selected.get("test") or {}).get("stream") or {}
    for part, figures in (("validation", stream), ("test", test)):
        if figures:
            events = (figures.get("hits") or 0) + (figures.get("misses") or 0)
            text += (f" Stream replay on the {part} groups: {fmt(figures.get('hits'))} of "
                     f"{events} events detected, {fmt(figures.get('false_alarms'))} false "
                     f"alarms.")
    base = selected.get("threshold_baseline") or {}
    saved = base.get("saved_ms_median")
    if isinstance(saved, int | float):
        text += (f" It fires {fmt(abs(saved))} ms {'earlier' if saved >= 0 else 'later'} "
                 f"(median) than the best threshold detector ({fmt(base.get('channel'))}).")
    return paragraph(text, "headline")


def _summary(selected: Mapping[str, Any] | None, dataset: Dataset, model: Any) -> str | None:
    if not selected:
        return None  # the headline says so
    npre, npost = selected.get("npre"), selected.get("npost")
    window_ms = None
    if isinstance(npre, int) and isinstance(npost, int):
        window_ms = (npre + 1 + npost) * 1000.0 / dataset.sample_rate_hz
    return selected_tables(selected, window_ms, model if isinstance(model, Mapping) else None)


def _operating_point(selected: Mapping[str, Any] | None,
                     spec: Mapping[str, Any]) -> str | None:
    """The validation threshold curve with the shipped threshold marked (SPEC §3)."""
    curve = (selected or {}).get("threshold_curve")
    if not isinstance(curve, Sequence) or not curve:
        return None
    chosen = as_float((selected or {}).get("decision_threshold"))
    fig = threshold_curve_figure([p for p in curve if isinstance(p, Mapping)], chosen)
    if fig is None:
        return None
    budget = _setting(spec, "max_false_alarms_per_hour")
    how = (f"the threshold meeting the budget of {fmt(budget)} false alarms per hour with the "
           f"most hits, then the least delay" if budget is not None
           else "the configured decision threshold")
    return figure(fig, f"Hits, false alarms per hour and median delay of the validation "
                       f"replay at each threshold; dashed: the shipped threshold ({how}).")


def _timings(timings: Any) -> str | None:
    if isinstance(timings, Mapping) and timings:
        return key_values(timings, "Timings")
    return None


def _stage_intro(result: Mapping[str, Any], name: str) -> str | None:
    found = stage(result, name)
    return paragraph(str(found["title"]), "sub") if found and found.get("title") else None


def _full_table(rows: list, what: str = "rows") -> str | None:
    body = generic_table(rows)
    if body is None or len(rows) > FULL_TABLE_ROWS:
        return body and paragraph(f"{len(rows)} {what}; the full table is in the job result.",
                                  "note")
    return details(f"All {len(rows)} {what}", body)


def _aligned(dataset: Dataset, train_names: Sequence[str], label: str) -> str | None:
    """S Figs. 2 and 5: the training recordings shifted so that the event is at t = 0."""
    what = "training recordings"
    try:
        training = dataset.select(train_names)
    except RecordingError:  # no training recording named: show them all
        training, what = dataset, "recordings"
    if not any(r.event_indices(label).size for r in training):
        return None
    fig = aligned_figure(training, label, before_s=2.0, after_s=1.0,
                         title=f"{training.name}: {len(training)} {what} "
                               f"aligned at '{label}' (S Fig. 2)")
    return figure(fig, f"{len(training)} {what}, one colour per group, shifted "
                       f"so that the '{label}' event is at t = 0 (at most 2 s before and 1 s "
                       "after it).")


def _channels_section(result: Mapping[str, Any]) -> list[str | None]:
    rows = stage_rows(result, "channels")
    fig = channels_figure(rows)
    return [_stage_intro(result, "channels"),
            fig and figure(fig, "Mean validation cost of every channel subset against its "
                                "number of channels (S Fig. 3); stars: the best subset of each "
                                "size, kept for the window-size stages."),
            _full_table(rows, "channel subsets") if rows else None]


def _windows_section(result: Mapping[str, Any]) -> list[str | None]:
    npost, npre = stage_rows(result, "npost"), stage_rows(result, "npre")
    fig = windows_figure(npost, npre)
    return [_stage_intro(result, "npost"), _stage_intro(result, "npre"),
            fig and figure(fig, "Cost J (×) and the penalised measures J1, J2 (○) against "
                                "npost and npre per configuration (S Fig. 4); the filled "
                                "marker is the chosen value.")]


def _svm_section(result: Mapping[str, Any]) -> list[str | None]:
    rows = stage_rows(result, "svm")
    if not rows:
        return []
    configs = best_configurations(rows)
    total = len({svm_config_key(r) for r in rows})
    parts = [_stage_intro(result, "svm")]
    if total > len(configs):
        parts.append(paragraph(f"The {len(configs)} configurations with the lowest cost of "
                               f"{total} are drawn; all are in S Table II below.", "note"))
    for group in configs:
        fig = svm_figure(group)
        if fig is not None:
            parts.append(figure(fig, "Primal SVM cost against P and dual SVM cost over (P, l), "
                                     "coarse grid as cells and refined points as circles; "
                                     "stars: the best point (S III-F-4)."))
    parts.append(table_two(rows))
    return parts


def _rnn_section(result: Mapping[str, Any]) -> list[str | None]:
    steps = rnn_steps({name: stage_rows(result, name) for name in RNN_STAGES})
    fig = rnn_figure(steps)
    return [*(_stage_intro(result, name) for name in RNN_STAGES),
            fig and figure(fig, "Precision, recall and F1 of each window the RNN search tried "
                                "(K Sec. II-C)."),
            k_table_one(steps)]


def _setting(spec: Mapping[str, Any], name: str) -> Any:
    settings = spec.get("settings") or {}
    return settings.get(name, getattr(Settings(), name))


def _replay_rules(spec: Mapping[str, Any], dataset: Dataset, label: str) -> ReplayRules:
    try:
        mode = Settings(replay=_setting(spec, "replay")).resolve(dataset, label).replay
    except (TypeError, ValueError):
        mode = "first"
    return ReplayRules(
        mode=mode,
        tolerance=int(_setting(spec, "label_tolerance")),
        max_delay=int(_setting(spec, "max_delay")),
        horizon=horizon_samples(float(_setting(spec, "threshold_horizon_s")),
                                dataset.sample_rate_hz),
        refractory=_setting(spec, "refractory"),
        arming=arming_samples(float(_setting(spec, "arming_s")), dataset.sample_rate_hz),
    )


def _replay(result: Mapping[str, Any], dataset: Dataset, train_names: Sequence[str],
            detector: Detector, baseline: ThresholdBaseline | None,
            recording: Recording | None, label: str) -> str | None:
    """One validation recording through the runtime detector and the threshold baseline."""
    if recording is None:
        train = set(train_names)
        candidates = [r for r in dataset if r.name not in train and r.event_indices(label).size]
        if not candidates:
            return None
        recording = candidates[0]
    rules = _replay_rules(result.get("spec") or {}, dataset, label)
    try:
        fig, facts = replay_figure(detector, recording, label, baseline, rules)
    except ValueError as error:  # e.g. a recording whose channels the detector lacks
        return paragraph(f"Recording {recording.name} could not be replayed: {error}", "note")
    return figure(fig, _replay_caption(facts, rules, baseline))


def _replay_caption(facts: ReplayFacts, rules: ReplayRules,
                    baseline: ThresholdBaseline | None) -> str:
    def times(values: Sequence[float] | None) -> str:
        return ", ".join(f"{v:.3f} s" for v in values) if values else "never"

    text = (f"Validation recording {facts.recording} (group {facts.group}), replay mode "
            f"{rules.mode}: event at {times(facts.events_s)}; the learned detector fires at "
            f"{times(facts.learned_s)}")
    if baseline is not None:
        text += f", the threshold on {baseline.channel} at {times(facts.baseline_s)}"
    if facts.saved_ms is not None:
        text += f": {facts.saved_ms:.0f} ms saved"
    return text + "."
