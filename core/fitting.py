"""Fit and evaluate one detector configuration end to end (SPEC §3).

Split by group, fit the preprocessing on the training recordings, train with hard-negative
mining, wrap the model in the runtime :class:`~core.runtime.Detector`, and evaluate it on
the validation recordings (window metrics, stream replay and the threshold baseline) and,
apart, on the test recordings (window metrics and stream replay: the test groups are
touched here only, by the detector that ships). The result's :meth:`FitResult.selected`
has the shape of SPEC §5's ``selected``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator

from .classifiers import make_classifier
from .config import DetectorConfig, Settings
from .evaluation import (
    ReplayOutcome,
    ThresholdBaseline,
    fit_threshold_baseline,
    horizon_samples,
    saved_ms,
    stream_replay,
    summarise_replay,
    threshold_replay,
    window_metrics,
)
from .operating_point import choose_threshold, threshold_curve
from .preparation import PreparedData
from .recordings import Dataset
from .runtime import Detector
from .seeding import derive_seed
from .training import MiningTrace, train_with_mining
from .windows import WindowSet


def build_classifier(config: DetectorConfig, settings: Settings, seed: int) -> BaseEstimator:
    """The unfitted estimator of a configuration, with the costs c_i of S.

    The RNN's weight initialisation is seeded by ``seed`` unless the configuration fixes it.
    """
    params = dict(config.params)
    if config.kind == "rnn":
        params.setdefault("n_channels", len(config.channels))
        params.setdefault("random_state", seed)
    return make_classifier(
        config.kind, cost_fp=settings.cost_fp, cost_fn=settings.cost_fn, **params
    )


@dataclass(eq=False)
class FitResult:
    """A trained detector with its evaluation on the validation recordings and, when the
    split has a test set, on the test recordings (``test`` None otherwise)."""

    config: DetectorConfig
    settings: Settings
    detector: Detector
    estimator: BaseEstimator
    trace: MiningTrace
    train_names: tuple[str, ...]
    validation_names: tuple[str, ...]
    validation_windows: WindowSet
    window: dict
    replay: list[ReplayOutcome]
    baseline: ThresholdBaseline | None
    baseline_replay: list[ReplayOutcome]
    test: PartEvaluation | None = None
    seed: int | None = None
    threshold_curve: list[dict] | None = None

    def stream(self) -> dict:
        return summarise_replay(self.replay, self.detector.sample_rate_hz)

    def test_figures(self) -> dict | None:
        """SPEC §5 ``selected.test``: window metrics and stream replay on the test groups."""
        if self.test is None:
            return None
        return {"window": _window_figures(self.test.window),
                "stream": summarise_replay(self.test.replay, self.detector.sample_rate_hz)}

    def threshold_baseline(self) -> dict | None:
        if self.baseline is None:
            return None
        rate = self.detector.sample_rate_hz
        summary = summarise_replay(self.baseline_replay, rate)
        saved = saved_ms(self.replay, self.baseline_replay, rate)
        return {
            **self.baseline.to_dict(),
            "hits": summary["hits"],
            "false_alarms": summary["false_alarms"],
            "misses": summary["misses"],
            "delay_ms_median": summary["delay_ms_median"],
            "saved_ms_median": float(np.median(saved)) if saved else None,
        }

    def classifier_params(self) -> dict[str, Any]:
        """The classifier's effective parameters (defaults included, costs excluded: they
        are settings of the whole job)."""
        return {
            k: v
            for k, v in sorted(self.estimator.get_params(deep=False).items())
            if k not in ("cost_fp", "cost_fn") and isinstance(v, int | float | str | None)
        }

    def test_windows(self, count: int = 8) -> np.ndarray:
        """A few preprocessed validation windows, half of them positive, for the bundle's
        test vectors (the runtime must reproduce their scores)."""
        y = self.validation_windows.y
        positives = np.flatnonzero(y > 0)[: count // 2]
        background = np.flatnonzero(y < 0)[: count - positives.size]
        return self.validation_windows.X[np.sort(np.concatenate([positives, background]))]

    def selected(self, initial: str | None = None) -> dict[str, Any]:
        """SPEC §5 ``selected``: configuration, the seed that trained it, validation and
        test metrics, threshold baseline."""
        return {
            **self.config.to_dict(),
            "params": self.classifier_params(),
            "initial": initial,
            "seed": self.seed,
            "decision_threshold": self.detector.threshold,
            "threshold_curve": self.threshold_curve,
            "validation": {"window": _window_figures(self.window), "stream": self.stream()},
            "test": self.test_figures(),
            "threshold_baseline": self.threshold_baseline(),
        }


@dataclass(eq=False)
class PartEvaluation:
    """The detector on the windows and recordings of one part (the test set)."""

    window: dict
    replay: list[ReplayOutcome]


def _window_figures(window: dict) -> dict:
    return {k: window[k] for k in ("fp", "fn", "cost", "precision", "recall", "f1")}


def fit_detector(
    dataset: Dataset,
    label: str,
    config: DetectorConfig,
    settings: Settings | None = None,
    *,
    seed: int = 0,
) -> FitResult:
    """Train ``config`` on the training groups and evaluate it on the validation groups."""
    return fit_prepared(PreparedData.build(dataset, label, settings, seed), config, seed=seed)


def fit_prepared(data: PreparedData, config: DetectorConfig, *, seed: int,
                 training_seed: int | None = None) -> FitResult:
    """:func:`fit_detector` on already prepared data (the search's final stage calls this).

    ``training_seed`` is the seed of hard-negative mining's initial selection; the search
    passes the seed of one of its own evaluations of the configuration, so the detector
    that ships is that evaluation retrained identically (same windows, same selection,
    same cost). Without it, a seed is derived from ``seed``.
    """
    settings = data.settings
    channels = config.channel_indices(data.channels)
    train_windows, validation_windows = data.windows(channels, config.npre, config.npost)
    if training_seed is None:
        training_seed = derive_seed(seed, "final", config.kind)
    model, trace = train_with_mining(
        build_classifier(config, settings, training_seed),
        train_windows,
        seed=training_seed,
        background_per_recording=settings.background_per_recording,
        mining_iterations=settings.mining_iterations,
        decision_threshold=settings.decision_threshold,
    )
    result = evaluate_model(data, config, model, trace, validation_windows)
    result.seed = int(training_seed)
    return result


def evaluate_model(
    data: PreparedData,
    config: DetectorConfig,
    model: BaseEstimator,
    trace: MiningTrace,
    validation_windows: WindowSet,
    test_windows: WindowSet | None = None,
) -> FitResult:
    """Wrap a trained model in the runtime detector and evaluate it (SPEC §3).

    The window metrics are taken on ``validation_windows`` and on ``test_windows`` (default:
    every window of the test recordings); the RNN passes the windows its procedure scores
    (K II-B: those before each event), so that its figures measure what it was trained for."""
    settings, label = data.settings, data.label
    detector = Detector(
        kind=model.kind,
        params=model.export_params(),
        dataset_channels=data.channels,
        channel_indices=config.channel_indices(data.channels),
        npre=config.npre,
        npost=config.npost,
        preprocessing=data.preprocessing,
        sample_rate_hz=data.sample_rate_hz,
        threshold=settings.decision_threshold,
        mode=settings.replay,
        refractory=settings.refractory,
        arming_s=settings.arming_s,
    )
    replay_args = {"mode": settings.replay, "tolerance": settings.label_tolerance,
                   "arming": detector.arming}
    curve = threshold_curve(detector, data.validation.recordings, label,
                            max_delay=settings.max_delay, refractory=settings.refractory,
                            **replay_args)
    if settings.max_false_alarms_per_hour is not None:
        detector.threshold = choose_threshold(curve, settings.max_false_alarms_per_hour)[
            "threshold"]
    window = window_metrics(
        validation_windows.y,
        detector.score_windows(validation_windows.X),
        cost_fp=settings.cost_fp,
        cost_fn=settings.cost_fn,
        threshold=detector.threshold,
    )
    replay = stream_replay(
        detector,
        data.validation.recordings,
        label,
        max_delay=settings.max_delay,
        refractory=settings.refractory,
        **replay_args,
    )
    baseline = fit_threshold_baseline(
        data.train.recordings,
        label,
        baseline_samples=settings.baseline_samples,
        horizon_s=settings.threshold_horizon_s,
        **replay_args,
    )
    baseline_replay = (
        threshold_replay(
            baseline,
            data.validation.recordings,
            label,
            horizon=horizon_samples(settings.threshold_horizon_s, data.sample_rate_hz),
            **replay_args,
        )
        if baseline is not None
        else []
    )
    test = (evaluate_part(data, detector, "test", config, windows=test_windows)
            if data.test is not None else None)
    return FitResult(
        config=config,
        settings=settings,
        detector=detector,
        estimator=model,
        trace=trace,
        train_names=tuple(r.name for r in data.train),
        validation_names=tuple(r.name for r in data.validation),
        validation_windows=validation_windows,
        window=window,
        replay=replay,
        baseline=baseline,
        baseline_replay=baseline_replay,
        test=test,
        threshold_curve=curve,
    )


def evaluate_part(data: PreparedData, detector: Detector, part: str,
                  config: DetectorConfig, *, windows: WindowSet | None = None
                  ) -> PartEvaluation:
    """Window metrics (on ``windows``, default every window of the part) and stream replay
    of ``detector`` on one part's recordings, with the trigger the validation replay uses."""
    settings = data.settings
    if windows is None:
        windows = data.window_set(part, config.channel_indices(data.channels), config.npre,
                                  config.npost)
    window = window_metrics(windows.y, detector.score_windows(windows.X),
                            cost_fp=settings.cost_fp, cost_fn=settings.cost_fn,
                            threshold=detector.threshold)
    replay = stream_replay(detector, data.part(part), data.label,
                           mode=settings.replay, tolerance=settings.label_tolerance,
                           max_delay=settings.max_delay, refractory=settings.refractory,
                           arming=detector.arming)
    return PartEvaluation(window, replay)
