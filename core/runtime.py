"""The real-time detector (SPEC §4): numpy only — no torch, no server.

:class:`Detector` scores a whole recording at once (:meth:`Detector.scan`, one batched
decision function) or one sample at a time (:meth:`Detector.push`, for a controller loop).
A score at sample ``s`` belongs to the window anchored at ``s − npost`` (SPEC §3). Stream
replay in :mod:`core.evaluation` runs this same class, so what is evaluated is what ships.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from .preprocessing import Preprocessing, baseline_mean
from .scoring import decision_scores
from .windows import remove_window_mean, window_length


class Detector:
    """A trained detector: classifier parameters plus the preprocessing and window geometry.

    ``channel_indices`` select the detector's channels among the recording's columns
    (``dataset_channels``); ``preprocessing.scale`` holds one factor per dataset channel.
    """

    def __init__(
        self,
        *,
        kind: str,
        params: Mapping[str, np.ndarray],
        dataset_channels: Sequence[str],
        channel_indices: Sequence[int],
        npre: int,
        npost: int,
        preprocessing: Preprocessing,
        sample_rate_hz: float,
        threshold: float = 0.0,
    ) -> None:
        self.kind = kind
        self.params = {k: np.asarray(v) for k, v in params.items()}
        self.dataset_channels = tuple(dataset_channels)
        self.channel_indices = tuple(int(i) for i in channel_indices)
        self.npre = int(npre)
        self.npost = int(npost)
        self.preprocessing = preprocessing
        self.sample_rate_hz = float(sample_rate_hz)
        self.threshold = float(threshold)
        self._select = list(self.channel_indices)
        self._scale = preprocessing.scale[self._select]
        self.reset()

    @property
    def channels(self) -> tuple[str, ...]:
        return tuple(self.dataset_channels[i] for i in self.channel_indices)

    @property
    def window_length(self) -> int:
        return window_length(self.npre, self.npost)

    # -- batch -----------------------------------------------------------------------------
    def windows(self, data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Preprocessed flattened windows of a T×C recording and their anchors."""
        prepared = self.preprocessing.prepare(self._check(data))
        return self.preprocessing.windows(prepared, self.channel_indices, self.npre, self.npost)

    def score_windows(self, X: np.ndarray) -> np.ndarray:
        """Decision values of preprocessed windows (one batched product)."""
        return decision_scores(self.kind, self.params, X)

    def scan(self, data: np.ndarray) -> np.ndarray:
        """Score at every sample of a T×C recording; NaN where no window ends yet."""
        X, anchors = self.windows(data)
        scores = np.full(data.shape[0], np.nan)
        if anchors.size:
            scores[anchors + self.npost] = self.score_windows(X)
        return scores

    # -- streaming -------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the stream: the next :meth:`push` is the recording's first sample."""
        length = self.window_length
        self._ring = np.zeros((2 * length, len(self._select)))
        self._baseline_rows = np.zeros((self.preprocessing.baseline_samples, len(self._select)))
        self._offset: np.ndarray | None = None
        self._count = 0

    def push(self, sample: np.ndarray) -> float | None:
        """Feed one sample (C values); the score of the window ending here, or None."""
        values = np.asarray(sample, dtype=np.float64).reshape(-1)[self._select]
        length, n = self.window_length, self._count
        # every sample is written twice so that the last L samples are one contiguous slice
        self._ring[n % length] = values
        self._ring[n % length + length] = values
        self._count = n + 1
        if self.preprocessing.offset == "baseline" and self._offset is None:
            b = self.preprocessing.baseline_samples
            self._baseline_rows[n] = values
            if n + 1 < b:
                return None
            self._offset = baseline_mean(self._baseline_rows, b)
        if n + 1 < length:
            return None
        start = (n + 1) % length
        raw = self._ring[start : start + length]
        if self.preprocessing.offset == "baseline":
            window = ((raw - self._offset) * self._scale).T[None]
        else:
            window = remove_window_mean((raw * self._scale).T[None])
        return float(self.score_windows(window.reshape(1, -1))[0])

    # -- detections ------------------------------------------------------------------------
    def detect(self, data: np.ndarray, mode: str = "first", refractory: int | None = None):
        """Sample indices where the detector fires (see :func:`detections`)."""
        return detections(self.scan(data), self.threshold, mode, refractory or self.window_length)

    def _check(self, data: np.ndarray) -> np.ndarray:
        data = np.asarray(data, dtype=np.float64)
        if data.ndim != 2 or data.shape[1] != len(self.dataset_channels):
            raise ValueError(
                f"expected a T×{len(self.dataset_channels)} array "
                f"({', '.join(self.dataset_channels)}), got shape {data.shape}"
            )
        return data


def detections(scores: np.ndarray, threshold: float, mode: str, refractory: int) -> np.ndarray:
    """Samples where ``scores`` exceed ``threshold``.

    Mode ``first`` keeps only the first (the guarded motion stops there); ``continuous``
    keeps every one, skipping ``refractory`` samples after each (SPEC §3).
    """
    above = np.flatnonzero(np.nan_to_num(scores, nan=-np.inf) > threshold)
    if mode == "first":
        return above[:1]
    if mode != "continuous":
        raise ValueError(f"unknown replay mode {mode!r}")
    kept: list[int] = []
    next_allowed = -1
    for s in above:  # a loop over detections only, never over samples
        if s >= next_allowed:
            kept.append(int(s))
            next_allowed = s + refractory
    return np.asarray(kept, dtype=np.int64)
