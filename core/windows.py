"""Windows (S III-B "sequences", K II-A) and their labels (SPEC §3), vectorised.

A window at anchor ``a`` holds samples ``a−npre … a+npost`` of the chosen channels,
``L = npre+1+npost`` samples, flattened channel by channel: row = [ch0 L samples, ch1 L
samples, …]. Extraction is one strided view (``sliding_window_view``) and one copy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

POSITIVE, IGNORED, BACKGROUND = 1, 0, -1


def window_length(npre: int, npost: int) -> int:
    """Samples per channel in a window: npre + 1 + npost."""
    return int(npre) + 1 + int(npost)


def anchor_range(n_samples: int, npre: int, npost: int, first_end: int = 0) -> tuple[int, int]:
    """Half-open range ``[start, stop)`` of anchors whose window fits in the recording.

    ``first_end`` is the first sample a window may end on (the causal baseline of
    :mod:`core.preprocessing` is known only from sample ``baseline_samples − 1`` on).
    """
    start = max(int(npre), int(first_end) - int(npost))
    stop = max(start, int(n_samples) - int(npost))
    return start, stop


def window_view(signal: np.ndarray, npre: int, npost: int) -> np.ndarray:
    """Read-only strided view (A, C, L) of every window of a T×C signal; row i ↔ anchor npre+i."""
    length = window_length(npre, npost)
    if signal.shape[0] < length:
        return np.empty((0, signal.shape[1], length), dtype=signal.dtype)
    return sliding_window_view(signal, length, axis=0)


def flatten(windows: np.ndarray) -> np.ndarray:
    """(A, C, L) windows → (A, C·L) rows flattened channel by channel (one copy)."""
    return windows.reshape(windows.shape[0], -1)


def remove_window_mean(windows: np.ndarray) -> np.ndarray:
    """Subtract each channel's mean over the window (offset removal ``window``, SPEC §3)."""
    return windows - windows.mean(axis=2, keepdims=True)


def anchor_labels(anchors: np.ndarray, events: np.ndarray, tolerance: int) -> np.ndarray:
    """Label each anchor: +1 at an event, 0 (ignored) within ``tolerance`` of one, else −1.

    ``events`` are the sample indices of the detector's label only; events of other labels
    are background (SPEC §3).
    """
    labels = np.full(anchors.shape, BACKGROUND, dtype=np.int8)
    if events.size == 0:
        return labels
    events = np.sort(events)
    # distance from each anchor to its nearest event, without an anchors × events matrix
    pos = np.searchsorted(events, anchors)
    left = events[np.clip(pos - 1, 0, events.size - 1)]
    right = events[np.clip(pos, 0, events.size - 1)]
    dist = np.minimum(np.abs(anchors - left), np.abs(anchors - right))
    labels[dist <= tolerance] = IGNORED
    labels[dist == 0] = POSITIVE
    return labels


@dataclass(frozen=True, eq=False)
class WindowSet:
    """Labelled windows of several recordings, ignored anchors dropped.

    ``X`` (N × D) preprocessed windows, ``y`` (N,) in {−1, +1}, ``recording`` (N,) the index
    of the recording each window comes from, ``anchor`` (N,) its anchor sample.
    """

    X: np.ndarray
    y: np.ndarray
    recording: np.ndarray
    anchor: np.ndarray

    @property
    def n_windows(self) -> int:
        return int(self.y.shape[0])

    def subset(self, mask_or_index: np.ndarray) -> WindowSet:
        return WindowSet(
            self.X[mask_or_index],
            self.y[mask_or_index],
            self.recording[mask_or_index],
            self.anchor[mask_or_index],
        )

    @staticmethod
    def concatenate(parts: list[WindowSet], n_features: int) -> WindowSet:
        if not parts:
            empty = np.empty(0, dtype=np.int64)
            return WindowSet(np.empty((0, n_features)), empty.astype(np.int8), empty, empty)
        return WindowSet(
            np.concatenate([p.X for p in parts]),
            np.concatenate([p.y for p in parts]),
            np.concatenate([p.recording for p in parts]),
            np.concatenate([p.anchor for p in parts]),
        )
