"""Cost-weighted least-squares classifier (Stolt et al., Sec. III-E-1, eqs. 2–5)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import scipy.linalg

from core.classifiers._base import BinaryCostClassifier


def _weighted_least_squares(
    X: np.ndarray, y_pm: np.ndarray, costs: np.ndarray
) -> tuple[np.ndarray, float]:
    """ŵ = (X̃ᵀCX̃)⁻¹X̃ᵀCY (S eq. 5) with X̃ = [X, 1]; returns (w, b).

    Solved as the least-squares problem min ‖√C (Y − X̃ŵ)‖² (S eq. 4) by an SVD-based
    ``lstsq`` instead of forming X̃ᵀCX̃: the normal equations square the condition number,
    and when X̃ᵀCX̃ is singular ``lstsq`` returns the minimum-norm minimiser of eq. (4).
    Singular values below eps·max(n, D+1) of the largest count as zero (numpy's default):
    with offset removal ``window`` every channel's window mean is 0 only up to rounding
    (~1e-16), and keeping that direction gave coefficients of ~1e12 whose scores were
    rounding noise (~1e-2) and could not be reproduced in float32 (model.onnx).
    """
    root = np.sqrt(costs)
    design = np.hstack([X, np.ones((X.shape[0], 1))]) * root[:, None]
    cutoff = np.finfo(np.float64).eps * max(design.shape)
    solution, *_ = scipy.linalg.lstsq(design, y_pm * root, cond=cutoff, lapack_driver="gelsd")
    return solution[:-1].copy(), float(solution[-1])


class LeastSquares(BinaryCostClassifier):
    """Weighted least-squares classifier with a bias (S eqs. 2–5).

    y(x) = wᵀx + b with (w, b) minimising Σ c_i (y_i − wᵀx_i − b)² (S eq. 4), the closed form
    of S eq. (5) with a column of ones appended for the bias; targets are y_i = +1 for the
    positive class ``classes_[1]`` and −1 otherwise. c_i = ``cost_fp`` on negatives,
    ``cost_fn`` on positives, times ``sample_weight``. A window is a transient when y(x) > 0.

    Parameters
    ----------
    cost_fp, cost_fn : float
        Costs of a false positive and of a false negative (S eq. 1), > 0.

    Attributes
    ----------
    coef_ : ndarray of shape (n_features,)
    intercept_ : float
    classes_ : ndarray of shape (2,)
    """

    kind: ClassVar[str] = "ls"
    _exported: ClassVar[dict[str, str]] = {"coef": "coef_", "intercept": "intercept_"}

    def __init__(self, cost_fp: float = 1.0, cost_fn: float = 1.0) -> None:
        self.cost_fp = cost_fp
        self.cost_fn = cost_fn

    def fit(self, X: Any, y: Any, sample_weight: Any = None) -> LeastSquares:
        """Fit ŵ by S eq. (5) on windows ``X`` (n × D) with labels ``y``."""
        X, y_pm, costs, _ = self._validate_training_data(X, y, sample_weight)
        self.coef_, self.intercept_ = _weighted_least_squares(X, y_pm, costs)
        return self
