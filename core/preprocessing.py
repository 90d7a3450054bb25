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

import numpy as np

from .runtime import OFFSETS, Preprocessing, baseline_mean  # numpy only, shipped in bundles

__all__ = ["OFFSETS", "Preprocessing", "baseline_mean", "fit_preprocessing"]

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
