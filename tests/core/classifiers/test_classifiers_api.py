"""The five classifiers as scikit-learn estimators, the factory, labels and exported models."""

from __future__ import annotations

import io

import numpy as np
import pytest
from numpy.testing import assert_array_equal
from sklearn.base import clone
from sklearn.utils.estimator_checks import parametrize_with_checks

from core.classifiers import (
    AdaBoostStumps,
    DualSVM,
    ElmanRNN,
    LeastSquares,
    PrimalSVM,
    make_classifier,
)
from core.scoring import KINDS, decision_scores

ESTIMATORS = [
    LeastSquares(),
    AdaBoostStumps(),
    PrimalSVM(),
    DualSVM(),
    ElmanRNN(),
    PrimalSVM(solver="cvxpy"),
    PrimalSVM(solver="interior_point"),
    DualSVM(solver="cvxpy"),
]


def expected_failed_checks(estimator) -> dict[str, str]:
    """Every exclusion, with its reason. Binary-only is a tag (multi_class=False), so sklearn
    skips its multiclass checks and runs check_classifier_not_supporting_multiclass."""
    if isinstance(estimator, PrimalSVM | DualSVM) and estimator.solver == "fast":
        # libsvm stops at its tolerance (tol=1e-5) and reaches the optimum along a different
        # path for repeated rows than for integer weights: the two fits agree to ~1e-6, not
        # to this check's rtol=1e-7 (sklearn lists the same exclusion for SVC). The weights
        # themselves are exact (C_i = P·c_i): the cvxpy solvers and the primal SVM's
        # interior point (stopped at 1e-10) pass the check.
        return {
            "check_sample_weight_equivalence_on_dense_data": (
                "libsvm's stopping tolerance: equal to ~1e-6, the check needs 1e-7"
            ),
        }
    return {}


@parametrize_with_checks(
    ESTIMATORS, expected_failed_checks=expected_failed_checks, xfail_strict=True
)
def test_sklearn_compatible(estimator, check):
    check(estimator)


def two_class_data(n: int = 80, d: int = 4, seed: int = 0):
    rng = np.random.default_rng(seed)
    y = np.where(np.arange(n) % 3 == 0, 1, -1)
    X = rng.normal(size=(n, d)) + 1.5 * y[:, None]
    return X, y


@pytest.mark.parametrize("kind", KINDS)
def test_factory_builds_every_kind_and_scores_like_the_runtime(kind):
    X, y = two_class_data()
    model = make_classifier(kind, cost_fp=2.0)
    assert model.kind == kind and model.cost_fp == 2.0
    model.fit(X, y)
    params = model.export_params()
    assert all(isinstance(v, np.ndarray) for v in params.values())
    # what a bundle stores (model.npz) and the numpy runtime reloads scores identically
    buffer = io.BytesIO()
    np.savez(buffer, **params)
    buffer.seek(0)
    with np.load(buffer) as reloaded:
        scores = decision_scores(kind, dict(reloaded), X)
    assert_array_equal(scores, model.decision_function(X))
    assert_array_equal(model.predict(X), np.where(scores > 0, 1, -1))
    params[next(iter(params))] *= 0  # a copy: the fitted model is unchanged
    assert_array_equal(model.decision_function(X), scores)


def test_factory_rejects_unknown_kinds_and_parameters():
    with pytest.raises(ValueError, match=r"unknown classifier kind 'svm'.*primal_svm"):
        make_classifier("svm")
    with pytest.raises(TypeError, match=r"no parameter.*gamma"):
        make_classifier("dual_svm", gamma=0.1)


@pytest.mark.parametrize("kind", KINDS)
def test_positive_class_is_the_larger_label(kind):
    """y in {−1, +1}: +1 (the transient) is classes_[1]; string labels sort the same way."""
    X, y = two_class_data(seed=1)
    numeric = make_classifier(kind).fit(X, y)
    assert numeric.classes_.tolist() == [-1, 1]
    assert np.mean(numeric.decision_function(X[y > 0]) > 0) > 0.9
    labels = np.where(y > 0, "snap", "background")  # "background" < "snap"
    named = make_classifier(kind).fit(X, labels)
    assert named.classes_.tolist() == ["background", "snap"]
    assert_array_equal(named.predict(X), np.where(numeric.predict(X) > 0, "snap", "background"))


@pytest.mark.parametrize(
    ("estimator", "message"),
    [
        (LeastSquares(cost_fp=0.0), "cost_fp must be a finite number > 0"),
        (AdaBoostStumps(n_rounds=0), "n_rounds must be an integer >= 1"),
        (PrimalSVM(solver="liblinear"), "solver must be one of"),
        (DualSVM(length_scale=-1.0), "length_scale must be"),
        (ElmanRNN(hidden_size=0), "hidden_size must be an integer >= 1"),
    ],
)
def test_invalid_parameters_are_reported_by_fit(estimator, message):
    X, y = two_class_data()
    clone(estimator)  # __init__ and clone accept anything: validation happens in fit
    with pytest.raises(ValueError, match=message):
        estimator.fit(X, y)


def test_one_class_left_by_the_weights_is_an_error():
    X, y = two_class_data()
    with pytest.raises(ValueError, match="zero on every sample of class 1"):
        LeastSquares().fit(X, y, sample_weight=(y < 0).astype(float))
