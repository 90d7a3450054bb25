"""The operating point (SPEC §3): the threshold curve on validation and a false-alarm budget.

The curve replays the detector (:func:`~core.evaluation.stream_replay`, the runtime's
trigger) on the validation recordings at candidate thresholds: just below each distinct
local maximum of the score (the thresholds where a detection appears or vanishes), plus
the configured threshold, at most :data:`MAX_POINTS` of them (the maxima around events
first, then the highest of the background's). Each point carries hits,
misses, false alarms, false alarms per hour of replayed signal and the median delay.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .evaluation import stream_replay, summarise_replay
from .recordings import Recording
from .runtime import Detector

MAX_POINTS = 200


def candidate_thresholds(scans: Sequence[np.ndarray], include: float,
                         max_points: int = MAX_POINTS,
                         event_peaks: Sequence[float] = ()) -> list[float]:
    """Sorted thresholds: just below each distinct local maximum of the scores, ``include``.

    A detection fires when the score exceeds the threshold, so the largest float below a
    peak is the highest threshold at which that peak still fires; the highest peak itself
    is a candidate too (nothing fires). Past ``max_points``, the ``event_peaks`` (the
    highest score within each event's hit interval: where hits change) are kept first,
    then the highest other peaks (where the last false alarms go), then evenly spaced
    ones (by rank) of the rest.
    """
    peaks = [_local_maxima(s) for s in scans]
    values = np.unique(np.concatenate(peaks)) if peaks else np.empty(0)
    room = max(max_points - 2, 1)
    events = _spread(np.unique(np.asarray(event_peaks, dtype=np.float64)), room)
    others = np.setdiff1d(values, events)
    room -= events.size
    highest = others[others.size - room // 2:] if room // 2 else others[:0]
    rest = _spread(others[: others.size - highest.size], room - highest.size)
    kept = np.concatenate([events, highest, rest])
    below = np.nextafter(kept, -np.inf)
    top = {float(values[-1])} if values.size else set()
    return sorted({float(t) for t in below} | top | {float(include)})


def _spread(values: np.ndarray, count: int) -> np.ndarray:
    """At most ``count`` of the sorted ``values``, evenly spaced by rank, the ends kept."""
    if values.size <= count:
        return values
    if count <= 0:
        return values[:0]
    return values[np.unique(np.linspace(0, values.size - 1, count).round().astype(int))]


def event_maxima(scores: np.ndarray, events: np.ndarray, *, npost: int, tolerance: int,
                 max_delay: int) -> list[float]:
    """The highest score among the samples that would hit each event (anchor = sample −
    npost within [e − tolerance, e + tolerance + max_delay]), for the events scored."""
    s = np.nan_to_num(np.asarray(scores, dtype=np.float64), nan=-np.inf)
    out = []
    for e in np.asarray(events, dtype=np.int64):
        lo, hi = max(int(e) - tolerance + npost, 0), min(int(e) + tolerance + max_delay + npost,
                                                         s.size - 1)
        if lo <= hi and np.isfinite(best := s[lo:hi + 1].max()):
            out.append(float(best))
    return out


def _local_maxima(scores: np.ndarray) -> np.ndarray:
    s = np.nan_to_num(np.asarray(scores, dtype=np.float64), nan=-np.inf)
    padded = np.concatenate([[-np.inf], s, [-np.inf]])
    mid = padded[1:-1]
    peak = (mid >= padded[:-2]) & (mid > padded[2:]) & np.isfinite(mid)
    return mid[peak]


def threshold_curve(
    detector: Detector,
    recordings: Sequence[Recording],
    label: str,
    *,
    mode: str,
    tolerance: int,
    max_delay: int,
    refractory: int | None,
    arming: int,
    max_points: int = MAX_POINTS,
) -> list[dict]:
    """Per candidate threshold (ascending): hits, misses, false alarms (and per hour of the
    recordings' signal) and median delay (ms) of the stream replay on ``recordings``."""
    scans = [detector.scan(r.data) for r in recordings]
    event_peaks = [m for r, scores in zip(recordings, scans, strict=True)
                   for m in event_maxima(scores, r.event_indices(label), npost=detector.npost,
                                         tolerance=tolerance, max_delay=max_delay)]
    hours = sum(len(r.data) for r in recordings) / detector.sample_rate_hz / 3600.0
    curve = []
    for threshold in candidate_thresholds(scans, detector.threshold, max_points, event_peaks):
        outcomes = stream_replay(detector, recordings, label, mode=mode, tolerance=tolerance,
                                 max_delay=max_delay, refractory=refractory, arming=arming,
                                 threshold=threshold, scans=scans)
        summary = summarise_replay(outcomes, detector.sample_rate_hz)
        curve.append({
            "threshold": threshold,
            "hits": summary["hits"],
            "misses": summary["misses"],
            "false_alarms": summary["false_alarms"],
            "false_alarms_per_hour": summary["false_alarms"] / hours if hours else 0.0,
            "delay_ms_median": summary["delay_ms_median"],
        })
    return curve


def choose_threshold(curve: Sequence[dict], max_false_alarms_per_hour: float) -> dict:
    """The curve point within the budget with the most hits, then the least median delay,
    then the lowest threshold. The curve's highest threshold fires on nothing, so a point
    within any budget ≥ 0 exists when the curve comes from :func:`threshold_curve`."""
    within = [p for p in curve if p["false_alarms_per_hour"] <= max_false_alarms_per_hour]
    if not within:
        raise ValueError("no threshold on the curve meets the false-alarm budget")

    def rank(p: dict) -> tuple:
        delay = p["delay_ms_median"]
        return (-p["hits"], np.inf if delay is None else delay, p["threshold"])

    return min(within, key=rank)
