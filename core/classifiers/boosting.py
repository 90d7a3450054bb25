"""Discrete AdaBoost over single-feature threshold stumps (Stolt et al., Sec. III-E-3)."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from core.classifiers._base import BinaryCostClassifier, check_count

#: Weighted errors are clipped below at this value; a stump at or below it is "perfect".
_EPS_MIN = 1e-10
#: α of a perfect stump at least: ½·ln((1 − ε_min)/ε_min) ≈ 11.5.
_ALPHA_PERFECT = 0.5 * math.log((1.0 - _EPS_MIN) / _EPS_MIN)


class _StumpSearch:
    """All candidate stumps of a training set, searched in O(n·D) per boosting round.

    Each feature is sorted once. A threshold lies between two consecutive distinct sorted
    values (their midpoint), so the samples at or below it are a prefix of the sorted
    order. With S_k = Σ_{i ≤ k} w_i y_i over that prefix, the weighted error of polarity +1
    (+1 above θ: it misses the positives below and the negatives above) is W⁻ + S_k and
    that of polarity −1 is W⁺ − S_k, so one cumulative sum per round scores every stump.
    """

    def __init__(self, X: np.ndarray, y_pm: np.ndarray) -> None:
        self.order = np.argsort(X, axis=0, kind="stable").T.copy()  # (D, n)
        xs = np.take_along_axis(X.T, self.order, axis=1)
        lo, hi = xs[:, :-1], xs[:, 1:]
        mid = 0.5 * (lo + hi)
        # x > θ must hold for hi and fail for lo; a midpoint of two adjacent floats can
        # round up to hi, and then lo itself is the threshold.
        self.thresholds = np.where(mid < hi, mid, lo)  # (D, n-1)
        self.invalid = np.where(hi > lo, 0.0, np.inf)  # no threshold between equal values
        self.y_pm = y_pm
        # weights sum to 1: the cumulative sums are exact to a few n·ε (absolute)
        self.tie_atol = max(1e-12, 8.0 * X.shape[0] * np.finfo(np.float64).eps)

    def best(self, w: np.ndarray) -> tuple[int, float, float] | None:
        """(feature, threshold, polarity) of least weighted error under weights ``w``.

        Errors within ``tie_atol`` of the least (rounding in the cumulative sums, which
        would otherwise depend on the sample order) are ties; they go to the lowest
        feature, then the lowest threshold, then polarity +1. ``None`` when no feature has
        two distinct values.
        """
        signed = w * self.y_pm
        total_pos = float(w[self.y_pm > 0].sum())
        total_neg = float(w.sum()) - total_pos
        prefix = np.cumsum(signed[self.order][:, :-1], axis=1)  # S_k, (D, n-1)
        err_plus = (total_neg + prefix) + self.invalid
        err_minus = (total_pos - prefix) + self.invalid
        least = min(err_plus.min(initial=np.inf), err_minus.min(initial=np.inf))
        if not np.isfinite(least):
            return None
        cut = least + self.tie_atol
        hit_plus = err_plus <= cut
        tied = hit_plus | (err_minus <= cut)
        feature, position = np.unravel_index(int(np.argmax(tied)), tied.shape)  # first tie
        polarity = 1.0 if hit_plus[feature, position] else -1.0
        return int(feature), float(self.thresholds[feature, position]), polarity


def _adaboost(
    X: np.ndarray, y_pm: np.ndarray, costs: np.ndarray, n_rounds: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Discrete AdaBoost (Freund & Schapire; S III-E-3); returns feature, θ, s, α arrays.

    Initial weights are the costs normalised to sum 1. Each round takes the stump of
    least weighted error ε, α = ½·ln((1 − ε)/ε), and reweights w_i ∝ w_i·exp(−α y_i h(x_i)).
    Stops when ε ≥ ½ (the stump is dropped: nothing better than chance is left) or when the
    stump is perfect (ε ≤ 1e-10): it is kept with α = max(11.5, 1 + Σ earlier α), so it
    alone decides the sign, as α → ∞ would.
    """
    keep = costs > 0  # zero-weight samples neither count nor create thresholds
    X, y_pm, costs = X[keep], y_pm[keep], costs[keep]
    search = _StumpSearch(X, y_pm)
    w = costs / costs.sum()
    stumps: list[tuple[int, float, float, float]] = []
    for _ in range(n_rounds):
        found = search.best(w)
        if found is None:
            break
        feature, threshold, polarity = found
        h = np.where(X[:, feature] > threshold, polarity, -polarity)
        eps = float(w[h != y_pm].sum())  # exact error of the chosen stump
        if eps >= 0.5:
            break
        if eps <= _EPS_MIN:
            alpha = max(_ALPHA_PERFECT, 1.0 + sum(s[3] for s in stumps))
            stumps.append((feature, threshold, polarity, alpha))
            break
        alpha = 0.5 * math.log((1.0 - eps) / eps)
        stumps.append((feature, threshold, polarity, alpha))
        w = w * np.exp(-alpha * y_pm * h)
        w /= w.sum()
    feature = np.array([s[0] for s in stumps], dtype=np.int64)
    threshold, polarity, alpha = (np.array([s[k] for s in stumps], dtype=np.float64)
                                  for k in (1, 2, 3))
    return feature, threshold, polarity, alpha


class AdaBoostStumps(BinaryCostClassifier):
    """Discrete AdaBoost of threshold stumps on single features (S Sec. III-E-3).

    F(x) = Σ_m α_m h_m(x), h_m(x) = s_m if x[f_m] > θ_m else −s_m; a window is a transient
    when F(x) > 0. The initial importance weights are the costs c_i (``cost_fp`` on
    negatives, ``cost_fn`` on positives, times ``sample_weight``), normalised, so the
    first stump minimises the cost function S eq. (1) on the training data; later rounds
    follow AdaBoost's reweighting. Thresholds are midpoints between consecutive distinct
    training values of a feature; the search is exhaustive over features, thresholds and
    polarities. See :func:`_adaboost` for α and the stopping rules. When no stump beats
    chance in the first round the ensemble is empty and every score is 0 (background).

    Parameters
    ----------
    n_rounds : int
        Maximum number of weak classifiers (S: N = 50).
    cost_fp, cost_fn : float
        Costs of a false positive and of a false negative (S eq. 1), > 0.

    Attributes
    ----------
    feature_ : ndarray of int64, threshold_, polarity_ (±1.0), alpha_ : ndarray of float64
        One entry per kept stump, in boosting order.
    classes_ : ndarray of shape (2,)
    """

    kind: ClassVar[str] = "boost"
    _exported: ClassVar[dict[str, str]] = {
        "feature": "feature_",
        "threshold": "threshold_",
        "polarity": "polarity_",
        "alpha": "alpha_",
    }

    def __init__(self, n_rounds: int = 50, cost_fp: float = 1.0, cost_fn: float = 1.0) -> None:
        self.n_rounds = n_rounds
        self.cost_fp = cost_fp
        self.cost_fn = cost_fn

    def fit(self, X: Any, y: Any, sample_weight: Any = None) -> AdaBoostStumps:
        """Boost up to ``n_rounds`` stumps on windows ``X`` (n × D) with labels ``y``."""
        n_rounds = check_count("n_rounds", self.n_rounds)
        X, y_pm, costs, _ = self._validate_training_data(X, y, sample_weight)
        self.feature_, self.threshold_, self.polarity_, self.alpha_ = _adaboost(
            X, y_pm, costs, n_rounds
        )
        return self
