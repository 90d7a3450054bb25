"""A registered detector at another threshold (SPEC §5 ``…/threshold``): same parameters,
new threshold, re-evaluated on the job's validation and test groups."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .config import DetectorConfig
from .evaluation import summarise_replay
from .fitting import _window_figures, evaluate_part
from .operating_point import choose_threshold
from .preparation import PreparedData
from .runtime import Detector


def new_threshold(selected: Mapping[str, Any], *, threshold: float | None,
                  max_false_alarms_per_hour: float | None) -> float:
    """``threshold`` as given, or the point of the version's validation threshold curve that
    meets ``max_false_alarms_per_hour`` (most hits, then least delay, then lowest)."""
    if threshold is not None:
        return float(threshold)
    curve = selected.get("threshold_curve")
    if not curve:
        raise ValueError("this version has no threshold curve (made before the operating "
                         "point existed); give a threshold instead")
    return float(choose_threshold(curve, float(max_false_alarms_per_hour))["threshold"])


def rethresholded(detector: Detector, threshold: float) -> Detector:
    """A copy of ``detector`` that triggers at ``threshold`` (parameters shared, unchanged)."""
    arguments = detector.__getstate__()["arguments"]
    return Detector(**{**arguments, "threshold": float(threshold)})


def reevaluate(detector: Detector, data: PreparedData) -> dict[str, Any]:
    """SPEC §5 ``validation`` and ``test`` figures of ``detector`` on the job's groups:
    window metrics and the stream replay (``test`` None without a test set)."""
    config = DetectorConfig(detector.kind, detector.channels, detector.npre, detector.npost)
    out: dict[str, Any] = {}
    for part in ("validation", "test"):
        if not data.part(part):
            out[part] = None
            continue
        evaluation = evaluate_part(data, detector, part, config)
        out[part] = {"window": _window_figures(evaluation.window),
                     "stream": summarise_replay(evaluation.replay, detector.sample_rate_hz)}
    return out
