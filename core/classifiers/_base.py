"""What every Transient classifier shares: input checks, per-sample costs, scoring.

Each estimator is a binary scikit-learn classifier whose decision function is computed by
:func:`core.scoring.decision_scores` from :meth:`export_params`, so the scores seen while
training are, bit for bit, the scores of the numpy runtime that ships in a bundle.

Labels: any two classes; ``classes_`` is their sorted order and the *positive* class (the
transient, S eq. 2: y = +1) is ``classes_[1]``. With y in {−1, +1} that is +1.
"""

from __future__ import annotations

import math
from numbers import Real
from typing import Any, ClassVar

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.multiclass import check_classification_targets, type_of_target
from sklearn.utils.validation import _check_sample_weight, check_is_fitted, validate_data

from core.scoring import decision_scores


def sample_costs(
    y_pm: np.ndarray,
    cost_fp: float,
    cost_fn: float,
    sample_weight: np.ndarray | None = None,
) -> np.ndarray:
    """Per-sample costs c_i of S eqs. (4)–(7): cost_fp where y_i = −1, cost_fn where y_i = +1.

    A false positive is a background window (y = −1) classified as a transient, so errors on
    negatives cost ``cost_fp`` and errors on positives cost ``cost_fn`` (S eq. 1). The result
    is multiplied element-wise by ``sample_weight`` when one is given.
    """
    costs = np.where(np.asarray(y_pm) > 0, float(cost_fn), float(cost_fp))
    if sample_weight is not None:
        costs = costs * np.asarray(sample_weight, dtype=np.float64)
    return costs


def check_positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    """``value`` as a finite float > 0 (≥ 0 with ``allow_zero``), else a ValueError naming it."""
    ok = isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be a finite number {bound}, got {value!r}")
    return float(value)


def check_count(name: str, value: Any, *, minimum: int = 1) -> int:
    """``value`` as an int ≥ ``minimum``, else a ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


class BinaryCostClassifier(ClassifierMixin, BaseEstimator):
    """Base of the five classifiers: binary labels, costs, shared scoring (not public)."""

    #: The :mod:`core.scoring` kind whose decision function this estimator uses.
    kind: ClassVar[str]
    #: exported parameter name → fitted attribute holding it.
    _exported: ClassVar[dict[str, str]]

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        # Binary only: sklearn then skips its multiclass checks and instead verifies that
        # fitting a multiclass target raises "Only binary classification is supported."
        tags.classifier_tags.multi_class = False
        tags.input_tags.sparse = False
        return tags

    # -- fitting helpers -----------------------------------------------------------------
    def _validate_training_data(
        self, X: Any, y: Any, sample_weight: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Validate ``X``, ``y``, ``sample_weight``; set ``classes_``.

        Returns X (float64), y as ±1 (+1 = ``classes_[1]``), the costs c_i of
        :func:`sample_costs` (cost_fp / cost_fn times the sample weight) and the sample
        weights (ones when None).
        """
        cost_fp = check_positive("cost_fp", self.cost_fp)
        cost_fn = check_positive("cost_fn", self.cost_fn)
        X, y = validate_data(self, X, y, dtype=np.float64, y_numeric=False)
        check_classification_targets(y)
        y_type = type_of_target(y, input_name="y", raise_unknown=True)
        if y_type != "binary":
            raise ValueError(
                "Only binary classification is supported. The type of the target "
                f"is {y_type}."
            )
        classes = np.unique(y)
        if classes.shape[0] != 2:
            raise ValueError(
                f"{type(self).__name__} needs samples of 2 classes (background and "
                f"transient), got 1 class: {classes.tolist()}"
            )
        sw = _check_sample_weight(
            sample_weight, X, dtype=np.float64, ensure_non_negative=True, copy=True
        )
        y_pm = np.where(y == classes[1], 1.0, -1.0)
        costs = sample_costs(y_pm, cost_fp, cost_fn, sw)
        for label, mask in ((classes[0], y_pm < 0), (classes[1], y_pm > 0)):
            if not np.any(costs[mask] > 0):
                raise ValueError(
                    f"sample_weight is zero on every sample of class {label}: "
                    "training needs positive weight on 2 classes"
                )
        self.classes_ = classes
        return X, y_pm, costs, sw

    # -- the shared runtime ---------------------------------------------------------------
    def _params(self) -> dict[str, np.ndarray]:
        return {name: np.asarray(getattr(self, attr)) for name, attr in self._exported.items()}

    def export_params(self) -> dict[str, np.ndarray]:
        """The fitted parameters, as :mod:`core.scoring` (and ``model.npz``) takes them.

        The arrays are copies: changing them does not change the estimator.
        """
        check_is_fitted(self)
        return {name: np.array(value, copy=True) for name, value in self._params().items()}

    def decision_function(self, X: Any) -> np.ndarray:
        """Score of each row of ``X`` (n × D); > 0 means the positive class ``classes_[1]``.

        Computed by :func:`core.scoring.decision_scores` from the exported parameters.
        """
        check_is_fitted(self)
        X = validate_data(self, X, dtype=np.float64, reset=False)
        return decision_scores(self.kind, self._params(), X)

    def predict(self, X: Any) -> np.ndarray:
        """``classes_[1]`` where :meth:`decision_function` > 0, else ``classes_[0]``."""
        scores = self.decision_function(X)
        return self.classes_[(scores > 0).astype(np.intp)]
