"""Windows (S III-B "sequences", K II-A) and their labels (SPEC §3), vectorised.

A window at anchor ``a`` holds samples ``a−npre … a+npost`` of the chosen channels,
``L = npre+1+npost`` samples, flattened channel by channel: row = [ch0 L samples, ch1 L
samples, …]. Extraction is one strided view (``sliding_window_view``) and one copy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .runtime import (  # the runtime holds the window geometry (numpy only)
    anchor_range,
    flatten,
    remove_window_mean,
    window_length,
    window_view,
)

POSITIVE, IGNORED, BACKGROUND = 1, 0, -1
__all__ = ["BACKGROUND", "IGNORED", "POSITIVE", "WindowSet", "anchor_labels", "anchor_range",
           "flatten", "remove_window_mean", "window_length", "window_view"]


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
