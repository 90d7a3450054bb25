"""One validation recording replayed through the runtime detector and the threshold
baseline (S IV: how much earlier the learned detector fires; K Figs. 4–5)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..evaluation import ThresholdBaseline, classify_detections, saved_ms
from ..plots import channel_unit
from ..recordings import Recording
from ..runtime import Detector, detections
from ._common import channel_list, kind_name, mpl_text, new_figure


@dataclass(frozen=True)
class ReplayRules:
    """How detections are taken and judged (SPEC §3 stream replay)."""

    mode: str = "first"
    tolerance: int = 2
    max_delay: int = 25
    horizon: int = 250  # the threshold baseline's hit interval and refractory period
    refractory: int | None = None
    arming: int = 0  # samples from the start of a recording before a detection counts


@dataclass(frozen=True)
class ReplayFacts:
    """What the replay figure shows, for the HTML caption."""

    recording: str
    group: str
    events_s: tuple[float, ...]
    learned_s: tuple[float, ...]
    baseline_s: tuple[float, ...] | None
    saved_ms: float | None


def _delay_text(sample: int, events: np.ndarray, rate: float) -> str:
    if events.size == 0:
        return ""
    nearest = events[np.argmin(np.abs(events - sample))]
    return f", event {(sample - nearest) * 1000.0 / rate:+.0f} ms"


def _mark(axes: list[Axes], samples: np.ndarray, rate: float, label: str, **style) -> None:
    for ax in axes:
        for k, s in enumerate(samples):
            ax.axvline(s / rate, label=label if (k == 0 and ax is axes[0]) else None, **style)


def replay_figure(
    detector: Detector,
    recording: Recording,
    label: str,
    baseline: ThresholdBaseline | None,
    rules: ReplayRules,
) -> tuple[Figure, ReplayFacts]:
    """The detector's channels (as the classifier sees them: offset removed, prescaled), the
    event, the learned detector's and the threshold baseline's detections as vertical
    lines, and below the decision scores and the baseline's thresholded signal."""
    data, rate = recording.data, recording.sample_rate_hz
    events = recording.event_indices(label)
    scores = detector.scan(data)
    fired = detections(scores, detector.threshold, rules.mode,
                       rules.refractory or detector.window_length, rules.arming)
    rows = 3 if baseline is not None else 2
    fig = new_figure(10.5, 2.2 * rows + 1.2)
    axes = list(fig.subplots(rows, 1, sharex=True, height_ratios=[2.0] + [1.3] * (rows - 1)))
    t = np.arange(recording.n_samples) / rate
    shown = _display_signal(detector, data)
    for k, name in enumerate(detector.channels):
        axes[0].plot(t, shown[:, k], lw=0.9, label=mpl_text(name))
    axes[0].set_ylabel("offset removed,\nprescaled")
    axes[1].plot(t, scores, color="#1f77b4", lw=0.9, label="decision value")
    axes[1].axhline(detector.threshold, color="grey", lw=0.8, ls=":", label="decision threshold")
    axes[1].set_ylabel(f"{kind_name(detector.kind)}\nscore")
    ours = classify_detections(recording.name, fired, events, npost=detector.npost,
                               tolerance=rules.tolerance, max_delay=rules.max_delay)
    _mark(axes, events, rate, f"'{mpl_text(label)}' event", color="k", lw=1.0, ls="--")
    learned = "learned detector: no detection"
    if fired.size:
        learned = f"learned detector fires at {fired[0] / rate:.3f} s" + _delay_text(
            fired[0], events, rate)
    _mark(axes, fired, rate, learned, color="#d62728", lw=1.6)
    base_fired, saved = None, None
    if baseline is not None:
        base_fired, saved = _baseline_panel(axes[2], baseline, recording, label, rules, ours)
        text = f"threshold on {mpl_text(baseline.channel)}: no detection"
        if base_fired.size:
            text = (f"threshold on {mpl_text(baseline.channel)} fires at "
                    f"{base_fired[0] / rate:.3f} s" + _delay_text(base_fired[0], events, rate))
        _mark(axes, base_fired, rate, text, color="#ff7f0e", lw=1.6, ls="-.")
    for ax in axes:
        ax.grid(True, lw=0.3, alpha=0.5)
    axes[0].legend(fontsize=7.5, loc="center left", bbox_to_anchor=(1.01, 0.5))
    axes[1].legend(fontsize=7.5, loc="center left", bbox_to_anchor=(1.01, 0.5))
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(_title(recording.name, detector, saved), fontsize=11)
    facts = ReplayFacts(
        recording=recording.name,
        group=recording.group,
        events_s=tuple(float(e / rate) for e in events),
        learned_s=tuple(float(s / rate) for s in fired),
        baseline_s=None if base_fired is None else tuple(float(s / rate) for s in base_fired),
        saved_ms=saved,
    )
    return fig, facts


def _display_signal(detector: Detector, data: np.ndarray) -> np.ndarray:
    """The detector's channels after its preprocessing; with ``window`` offset removal
    (applied per window, not to the signal) each channel's median is removed for display."""
    prepared = detector.preprocessing.prepare(data)[:, list(detector.channel_indices)]
    if detector.preprocessing.offset == "window":
        prepared = prepared - np.median(prepared, axis=0)
    return prepared


def _baseline_panel(ax: Axes, baseline: ThresholdBaseline, recording: Recording, label: str,
                    rules: ReplayRules, ours) -> tuple[np.ndarray, float | None]:
    """The baseline's signal polarity·(x − baseline) and threshold; its detections and the
    ms the learned detector saves on this recording (median over events hit by both)."""
    rate = recording.sample_rate_hz
    signal = baseline.signal(recording.data)
    fired = detections(signal, baseline.threshold, rules.mode, rules.horizon, rules.arming)
    theirs = classify_detections(recording.name, fired, recording.event_indices(label),
                                 npost=0, tolerance=rules.tolerance, max_delay=rules.horizon)
    saved = saved_ms([ours], [theirs], rate)
    name = mpl_text(baseline.channel)
    text = f"{name} − baseline" if baseline.polarity > 0 else f"−({name} − baseline)"
    unit = channel_unit(baseline.channel)
    ax.plot(np.arange(recording.n_samples) / rate, signal, color="#8c564b", lw=0.9,
            label=text)
    ax.axhline(baseline.threshold, color="grey", lw=0.8, ls=":", label="baseline threshold")
    ax.set_ylabel(f"threshold signal\n[{unit}]" if unit else "threshold signal")
    ax.legend(fontsize=7.5, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return fired, (float(np.median(saved)) if saved else None)


def _title(name: str, detector: Detector, saved: float | None) -> str:
    head = (f"Replay of {mpl_text(name)} · {kind_name(detector.kind)} on "
            f"{channel_list(detector.channels, 36)}")
    if saved is None:
        return head
    verb = "earlier" if saved >= 0 else "later"
    return f"{head} · fires {abs(saved):.0f} ms {verb} than the threshold baseline"
