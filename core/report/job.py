"""The report of a finished search, from its result, final record and prepared data."""

from __future__ import annotations

from typing import Any

from ..evaluation import fit_threshold_baseline
from ..preparation import PreparedData
from ..runtime import arming_samples
from ..search import detector_from_record
from ._render import render_report


def job_report(result: dict[str, Any], final: dict[str, Any], data: PreparedData) -> str:
    """The HTML report of ``result``: the selected detector (``final`` record) and the
    threshold baseline fitted on the training recordings, replayed on the first validation
    recording (S IV)."""
    settings = data.settings
    baseline = fit_threshold_baseline(
        data.train.recordings, data.label, mode=settings.replay,
        tolerance=settings.label_tolerance, baseline_samples=settings.baseline_samples,
        horizon_s=settings.threshold_horizon_s,
        arming=arming_samples(settings.arming_s, data.sample_rate_hz))
    return render_report(result, dataset=data.dataset, train_names=[r.name for r in data.train],
                         detector=detector_from_record(final), baseline=baseline,
                         replay_recording=data.validation.recordings[0], label=data.label)
