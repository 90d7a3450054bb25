"""Evaluation of SPEC §3 on validation recordings: window metrics, stream replay, baseline.

- window level: fp, fn, cost J (S eq. 1), precision, recall, F1 (K eq. 7);
- stream replay: the runtime :class:`~core.runtime.Detector` runs causally over each
  recording; a detection at sample ``s`` belongs to the window anchored at ``s − npost``
  and is a hit when that anchor lies in ``[e − tol, e + tol + max_delay]`` of an event e;
- threshold baseline: the best single-channel threshold detector that raises no false alarm
  on the training recordings, and how many ms later than the learned detector it fires
  (S IV: the 0.31 s, 15 % result).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .preprocessing import baseline_mean
from .recordings import Recording
from .runtime import Detector, detections
from .training import count_errors, window_cost


def window_metrics(
    y: np.ndarray, scores: np.ndarray, *, cost_fp: float, cost_fn: float, threshold: float = 0.0
) -> dict:
    """fp, fn, cost (S eq. 1), precision, recall and F1 (K eq. 7) of thresholded scores.

    Precision (recall) is 1 when nothing is predicted (nothing is positive): no error made.
    """
    return metrics_from_counts(*count_errors(y, scores, threshold), cost_fp=cost_fp,
                               cost_fn=cost_fn)


def metrics_from_counts(
    tp: int, fp: int, fn: int, tn: int, *, cost_fp: float, cost_fn: float
) -> dict:
    """The metrics of :func:`window_metrics` from the four counts."""
    precision = tp / (tp + fp) if tp + fp else 1.0
    recall = tp / (tp + fn) if tp + fn else 1.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return {
        "tp": tp,
        "fp": fp,
        "fn": fn,
        "tn": tn,
        "cost": window_cost(fp, fn, cost_fp, cost_fn),
        "precision": precision,
        "recall": recall,
        "f1": f1,
    }


@dataclass
class ReplayOutcome:
    """Stream replay of one recording: detections split into hits and false alarms."""

    name: str
    detections: list[int]
    hits: dict[int, int] = field(default_factory=dict)  # event index → first hitting sample
    false_alarms: list[int] = field(default_factory=list)
    misses: list[int] = field(default_factory=list)


def classify_detections(
    name: str,
    fired: np.ndarray,
    events: np.ndarray,
    *,
    npost: int,
    tolerance: int,
    max_delay: int,
) -> ReplayOutcome:
    """Split detections into hits (anchor within an event's interval) and false alarms."""
    outcome = ReplayOutcome(name, [int(s) for s in fired])
    anchors = fired - npost
    inside = (anchors[:, None] >= events[None, :] - tolerance) & (
        anchors[:, None] <= events[None, :] + tolerance + max_delay
    )
    for k, s in enumerate(fired):
        hit = np.flatnonzero(inside[k])
        if hit.size == 0:
            outcome.false_alarms.append(int(s))
        else:
            # the latest event whose interval holds it: the nearest one it can follow
            outcome.hits.setdefault(int(events[hit[-1]]), int(s))
    outcome.misses = [int(e) for e in events if int(e) not in outcome.hits]
    return outcome


def summarise_replay(outcomes: Sequence[ReplayOutcome], sample_rate_hz: float) -> dict:
    """Totals of a stream replay; delays ``s − event`` in ms."""
    delays = [
        (s - e) * 1000.0 / sample_rate_hz for o in outcomes for e, s in sorted(o.hits.items())
    ]
    return {
        "recordings": len(outcomes),
        "hits": sum(len(o.hits) for o in outcomes),
        "false_alarms": sum(len(o.false_alarms) for o in outcomes),
        "misses": sum(len(o.misses) for o in outcomes),
        "delay_ms_median": float(np.median(delays)) if delays else None,
        "delay_ms_max": float(np.max(delays)) if delays else None,
    }


def stream_replay(
    detector: Detector,
    recordings: Sequence[Recording],
    label: str,
    *,
    mode: str | None = None,
    tolerance: int,
    max_delay: int,
    refractory: int | None = None,
    arming: int | None = None,
    threshold: float | None = None,
    scans: Sequence[np.ndarray] | None = None,
) -> list[ReplayOutcome]:
    """Run the runtime detector over each recording and classify its detections.

    The detections are :meth:`Detector.detect`'s (the trigger that ``push`` applies too);
    ``mode``, ``refractory``, ``arming`` (samples) and ``threshold`` default to the
    detector's own. ``scans`` (one :meth:`Detector.scan` per recording) spares rescoring
    when the same recordings are replayed at several thresholds (the threshold curve).
    """
    outcomes = []
    threshold = detector.threshold if threshold is None else threshold
    for k, rec in enumerate(recordings):
        scores = detector.scan(rec.data) if scans is None else scans[k]
        fired = detections(scores, threshold, mode or detector.mode,
                           refractory or detector.refractory,
                           detector.arming if arming is None else arming)
        outcomes.append(
            classify_detections(
                rec.name,
                fired,
                rec.event_indices(label),
                npost=detector.npost,
                tolerance=tolerance,
                max_delay=max_delay,
            )
        )
    return outcomes


@dataclass(frozen=True)
class ThresholdBaseline:
    """A single-channel threshold detector: fires when polarity·(x_c − baseline) > threshold."""

    channel: str
    channel_index: int
    polarity: int
    threshold: float
    baseline_samples: int

    def signal(self, data: np.ndarray) -> np.ndarray:
        """The thresholded signal; NaN until the causal baseline is known."""
        x = data[:, self.channel_index]
        v = self.polarity * (x - baseline_mean(x, self.baseline_samples))
        v[: self.baseline_samples - 1] = np.nan
        return v

    def to_dict(self) -> dict:
        return {
            "channel": self.channel,
            "direction": "above" if self.polarity > 0 else "below",
            "threshold": self.polarity * self.threshold,
        }


def horizon_samples(horizon_s: float, sample_rate_hz: float) -> int:
    """The threshold baseline's hit interval after an event, in samples (at least 1)."""
    return max(round(horizon_s * sample_rate_hz), 1)


def _allowed_mask(n: int, events: np.ndarray, tolerance: int, horizon: int) -> np.ndarray:
    allowed = np.zeros(n, dtype=bool)
    for e in events:
        allowed[max(e - tolerance, 0) : e + tolerance + horizon + 1] = True
    return allowed


def _forbidden_mask(n: int, events: np.ndarray, mode: str, tolerance: int, horizon: int):
    """Samples where a crossing is a false alarm: before the first event (mode ``first``)
    or outside every event's interval (mode ``continuous``)."""
    if mode == "first":
        forbidden = np.ones(n, dtype=bool)
        if events.size:
            forbidden[max(int(events.min()) - tolerance, 0) :] = False
        return forbidden
    return ~_allowed_mask(n, events, tolerance, horizon)


def fit_threshold_baseline(
    recordings: Sequence[Recording],
    label: str,
    *,
    mode: str,
    tolerance: int,
    baseline_samples: int,
    horizon_s: float,
    arming: int = 0,
) -> ThresholdBaseline | None:
    """The best single-channel threshold with no false alarm on ``recordings`` (training).

    For every channel and sign the threshold is the largest value the baseline-removed
    signal takes where a crossing would be a false alarm; the detector kept is the one
    that misses fewest events, then fires earliest (median delay). Crossings before
    ``arming`` samples do not count. None if no channel detects any event within the horizon.
    """
    if not recordings:
        return None
    rate = recordings[0].sample_rate_hz
    horizon = horizon_samples(horizon_s, rate)
    best_key, best = None, None
    for c, name in enumerate(recordings[0].channels):
        for polarity in (1, -1):
            candidate = ThresholdBaseline(name, c, polarity, -np.inf, baseline_samples)
            signals = [candidate.signal(r.data) for r in recordings]
            theta = -np.inf
            for rec, v in zip(recordings, signals, strict=True):
                forbidden = _forbidden_mask(
                    len(v), rec.event_indices(label), mode, tolerance, horizon
                )
                forbidden[:arming] = False  # crossings before arming never count
                values = v[forbidden & ~np.isnan(v)]
                if values.size:
                    theta = max(theta, float(values.max()))
            candidate = ThresholdBaseline(name, c, polarity, theta, baseline_samples)
            outcomes = threshold_replay(candidate, recordings, label, mode=mode,
                                        tolerance=tolerance, horizon=horizon, arming=arming)
            summary = summarise_replay(outcomes, rate)
            if summary["hits"] == 0:
                continue
            key = (summary["misses"], summary["delay_ms_median"])
            if best_key is None or key < best_key:
                best_key, best = key, candidate
    return best


def threshold_replay(
    baseline: ThresholdBaseline,
    recordings: Sequence[Recording],
    label: str,
    *,
    mode: str,
    tolerance: int,
    horizon: int,
    arming: int = 0,
) -> list[ReplayOutcome]:
    """Stream replay of the threshold detector (its detection is the crossing sample).

    In mode ``continuous`` a crossing is followed by a refractory period of ``horizon``
    samples, as long as the interval in which it counts as a hit; no crossing counts
    before ``arming`` samples, as for the learned detector.
    """
    outcomes = []
    for rec in recordings:
        fired = detections(baseline.signal(rec.data), baseline.threshold, mode, horizon, arming)
        outcomes.append(
            classify_detections(
                rec.name,
                fired,
                rec.event_indices(label),
                npost=0,
                tolerance=tolerance,
                max_delay=horizon,
            )
        )
    return outcomes


def saved_ms(
    learned: Sequence[ReplayOutcome], baseline: Sequence[ReplayOutcome], sample_rate_hz: float
) -> list[float]:
    """Per event hit by both: how many ms earlier the learned detector fires."""
    saved = []
    for ours, theirs in zip(learned, baseline, strict=True):
        for event, s in ours.hits.items():
            if event in theirs.hits:
                saved.append((theirs.hits[event] - s) * 1000.0 / sample_rate_hz)
    return saved
