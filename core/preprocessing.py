"""Preprocessing of SPEC §3 (S III-B): offset removal and prescaling, fitted on training data.

Offset removal ``baseline`` subtracts each channel's mean over the first
``baseline_samples`` of the recording (causal: a window may only end once the baseline is
known); ``window`` subtracts each channel's mean over the window itself. Prescaling
multiplies every channel by a factor fitted on the training recordings so that all channels
have about the same magnitude. The same :class:`Preprocessing` is stored in the bundle and
applied by the runtime, so training, evaluation and detection see identical windows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .windows import anchor_range, flatten, remove_window_mean, window_view

OFFSETS = ("baseline", "window")


@dataclass(frozen=True, eq=False)
class Preprocessing:
    """Fitted preprocessing: offset mode, baseline length and one scale per dataset channel."""

    offset: str
    baseline_samples: int
    scale: np.ndarray

    def __post_init__(self) -> None:
        if self.offset not in OFFSETS:
            raise ValueError(f"offset must be one of {OFFSETS}, got {self.offset!r}")
        if self.baseline_samples < 1:
            raise ValueError("baseline_samples must be ≥ 1")
        scale = np.asarray(self.scale, dtype=np.float64).copy()
        scale.setflags(write=False)
        object.__setattr__(self, "scale", scale)
        object.__setattr__(self, "baseline_samples", int(self.baseline_samples))

    @property
    def first_end(self) -> int:
        """The first sample a window may end on (causality of the baseline)."""
        return self.baseline_samples - 1 if self.offset == "baseline" else 0

    def prepare(self, data: np.ndarray) -> np.ndarray:
        """The recording's T×C signal with the baseline removed (mode ``baseline``) and scaled."""
        if self.offset == "baseline":
            return (data - baseline_mean(data, self.baseline_samples)) * self.scale
        return data * self.scale

    def windows(
        self, prepared: np.ndarray, channels: Sequence[int], npre: int, npost: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Flattened windows (A × C'·L) of a prepared signal and their anchors (A,)."""
        start, stop = anchor_range(prepared.shape[0], npre, npost, self.first_end)
        view = window_view(prepared[:, list(channels)], npre, npost)[start - npre : stop - npre]
        if self.offset == "window":
            view = remove_window_mean(view)
        return flatten(view), np.arange(start, stop, dtype=np.int64)

    def to_dict(self) -> dict:
        return {
            "offset": self.offset,
            "baseline_samples": self.baseline_samples,
            "scale": [float(s) for s in self.scale],
        }

    @classmethod
    def from_dict(cls, d: dict) -> Preprocessing:
        return cls(d["offset"], int(d["baseline_samples"]), np.asarray(d["scale"], dtype=float))


def baseline_mean(data: np.ndarray, baseline_samples: int) -> np.ndarray:
    """Each channel's mean over the first ``baseline_samples`` samples."""
    return data[:baseline_samples].mean(axis=0)


def fit_preprocessing(
    training_data: Sequence[np.ndarray], offset: str, baseline_samples: int
) -> Preprocessing:
    """Fit the prescaling on training recordings (S III-B).

    Each channel's scale is 1/σ, σ the standard deviation of its samples over all training
    recordings after removing each recording's own mean, so channel magnitudes match
    regardless of the offset mode; a constant channel keeps scale 1.
    """
    if not training_data:
        raise ValueError("no training recordings to fit the preprocessing on")
    n_channels = training_data[0].shape[1]
    sum_sq = np.zeros(n_channels)
    count = 0
    for data in training_data:
        centred = data - data.mean(axis=0)
        sum_sq += (centred * centred).sum(axis=0)
        count += data.shape[0]
    sigma = np.sqrt(sum_sq / max(count, 1))
    scale = np.where(sigma > 0, 1.0 / np.where(sigma > 0, sigma, 1.0), 1.0)
    return Preprocessing(offset, baseline_samples, scale)
