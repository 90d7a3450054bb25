"""Shared data for the classifier tests: small synthetic window problems."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest


def blobs(
    n: int,
    d: int,
    *,
    separation: float = 1.0,
    pos_fraction: float = 0.3,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Two Gaussian classes, y in {−1, +1}; the mean shift falls off over the features."""
    rng = np.random.default_rng(seed)
    y = np.where(rng.random(n) < pos_fraction, 1, -1)
    y[:2] = [1, -1]  # both classes, whatever the seed
    X = rng.normal(size=(n, d)) + separation * y[:, None] * np.linspace(1.0, 0.3, d)
    return X, y


@pytest.fixture
def make_blobs() -> Callable[..., tuple[np.ndarray, np.ndarray]]:
    """:func:`blobs` as a fixture."""
    return blobs


def count_errors(y_true: np.ndarray, y_pred: np.ndarray) -> tuple[int, int]:
    """(false positives, false negatives) with +1 the positive class."""
    fp = int(np.sum((y_pred > 0) & (y_true < 0)))
    fn = int(np.sum((y_pred < 0) & (y_true > 0)))
    return fp, fn


@pytest.fixture
def errors() -> Callable[[np.ndarray, np.ndarray], tuple[int, int]]:
    """:func:`count_errors` as a fixture."""
    return count_errors
