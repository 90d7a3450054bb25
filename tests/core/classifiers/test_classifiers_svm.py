"""PrimalSVM and DualSVM: the fast (libsvm), the primal interior point and the exact
(cvxpy) solvers solve one problem.

Agreement as SPEC §3 requires it, on several problems: the same support vectors and
decision values within 1e-3 relative, |f_fast − f_cvxpy| ≤ 1e-3·max(1, |f_cvxpy|), on the
training windows and on fresh ones. A support vector is a training row with
a_i > 1e-6·P·c_i (core.classifiers._svm.SV_RTOL): libsvm's duals are exactly 0 off its
active set; Clarabel's and the primal interior point's are ~1e-12·P·c_i there and
≥ 1e-3·P·c_i on these problems.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from sklearn.svm import SVC

from core.classifiers import DualSVM, PrimalSVM
from core.classifiers._svm import intercept_eq9
from core.scoring import gaussian_kernel

PROBLEMS = {
    # name: (n, d, separation, estimator parameters, sample weights?)
    "separable": (80, 3, 3.0, {}, False),
    "overlapping": (150, 4, 0.7, {}, False),
    "cost_fp=10": (120, 3, 1.0, {"cost_fp": 10.0}, False),
    "sample_weight": (200, 5, 1.0, {"P": 3.0, "cost_fn": 2.0}, True),
    "small_P": (60, 2, 1.0, {"P": 0.05}, False),
}


def relative_gap(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))))


def fit_both(cls, make_blobs, name, **extra):
    n, d, separation, params, weighted = PROBLEMS[name]
    X, y = make_blobs(n, d, separation=separation, seed=len(name))
    sw = np.random.default_rng(7).integers(0, 4, n).astype(float) if weighted else None
    models = {s: cls(solver=s, **params, **extra).fit(X, y, sample_weight=sw)
              for s in ("fast", "cvxpy")}
    X_eval = np.vstack([X, np.random.default_rng(8).normal(size=(200, d)) * 2.0])
    return models["fast"], models["cvxpy"], X, y, X_eval


@pytest.mark.parametrize("name", list(PROBLEMS))
@pytest.mark.parametrize("cls", [PrimalSVM, DualSVM])
def test_fast_and_cvxpy_solvers_agree(cls, name, make_blobs):
    extra = {"length_scale": 6.0} if cls is DualSVM else {}
    fast, exact, _, _, X_eval = fit_both(cls, make_blobs, name, **extra)
    assert_array_equal(fast.support_, exact.support_)  # both in ascending row order
    assert relative_gap(fast.decision_function(X_eval), exact.decision_function(X_eval)) <= 1e-3
    assert_array_equal(fast.predict(X_eval), exact.predict(X_eval))
    if cls is DualSVM:  # a positive-definite kernel: the dual solution is unique
        scale = np.abs(exact.dual_coef_).max()
        assert_allclose(fast.dual_coef_, exact.dual_coef_, atol=1e-3 * scale)


def test_without_margin_support_vectors_both_take_the_kkt_midpoint(make_blobs):
    # balanced classes, equal costs and a tiny P: every a_i sits at its bound P·c_i
    X, y = make_blobs(40, 2, separation=0.5, seed=5)
    y = np.where(np.arange(40) % 2 == 0, 1, -1)
    fast = DualSVM(P=1e-3, solver="fast").fit(X, y)
    exact = DualSVM(P=1e-3, solver="cvxpy").fit(X, y)
    assert len(exact.support_) == 40 and np.allclose(np.abs(exact.dual_coef_), 1e-3)
    K = gaussian_kernel(X, X, 1.0)
    a = np.full(40, 1e-3)
    g = K @ (a * y)
    r = y - g  # y_i − Σ_j a_j y_j k(x_i, x_j): all at the bound, so b ∈ [max r⁻, min r⁺]
    assert r[y < 0].max() <= r[y > 0].min()
    expected = 0.5 * (r[y < 0].max() + r[y > 0].min())
    assert intercept_eq9(g, y.astype(float), a, a) == pytest.approx(expected)
    assert exact.intercept_ == pytest.approx(expected, rel=1e-6)
    assert fast.intercept_ == pytest.approx(expected, rel=1e-3)


@pytest.mark.parametrize(("cls", "kernel"), [(PrimalSVM, {"kernel": "linear"}),
                                             (DualSVM, {"kernel": "rbf", "gamma": 1 / 6.0})])
def test_exported_parameters_reproduce_libsvm(cls, kernel, make_blobs):
    """The numpy runtime scores a fast-solver model exactly as libsvm itself does."""
    X, y = make_blobs(120, 4, seed=9)
    X = X + 3.0
    extra = {"length_scale": 6.0} if cls is DualSVM else {}
    model = cls(P=2.0, cost_fp=4.0, **extra).fit(X, y)
    center = X.mean(axis=0) if cls is PrimalSVM else 0.0  # PrimalSVM solves on centred X
    svc = SVC(C=2.0, tol=model.tol, **kernel).fit(
        X - center, y, sample_weight=np.where(y < 0, 4.0, 1.0))
    X_eval = np.random.default_rng(1).normal(size=(100, 4))
    assert_allclose(model.decision_function(X_eval), svc.decision_function(X_eval - center),
                    rtol=1e-9, atol=1e-9)
    assert_array_equal(model.support_, np.sort(svc.support_))


@pytest.mark.parametrize(("cls", "solver"), [
    (PrimalSVM, "fast"), (PrimalSVM, "interior_point"), (PrimalSVM, "cvxpy"),
    (DualSVM, "fast"), (DualSVM, "cvxpy")])
def test_zero_weight_removes_the_sample_and_indices_stay_the_callers(cls, solver, make_blobs):
    X, y = make_blobs(70, 3, seed=11)
    sw = np.ones(70)
    sw[::4] = 0.0
    weighted = cls(solver=solver).fit(X, y, sample_weight=sw)
    kept = np.flatnonzero(sw > 0)
    removed = cls(solver=solver).fit(X[kept], y[kept])
    assert_array_equal(weighted.support_, kept[removed.support_])
    assert not np.isin(weighted.support_, np.flatnonzero(sw == 0)).any()
    assert_allclose(weighted.decision_function(X), removed.decision_function(X), atol=1e-6)


def test_primal_svm_solves_eq6_not_liblinear(make_blobs):
    """eq. (6) leaves b unregularised: shifting every window shifts only b, never w."""
    X, y = make_blobs(100, 3, separation=1.0, seed=12)
    base = PrimalSVM(P=1.0).fit(X, y)
    shifted = PrimalSVM(P=1.0).fit(X + 50.0, y)
    assert_allclose(shifted.coef_, base.coef_, rtol=1e-4, atol=1e-6)
    assert_allclose(shifted.decision_function(X + 50.0), base.decision_function(X), atol=1e-4)


def _duplicated(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every third row repeated (identical windows occur in real recordings)."""
    rows = np.concatenate([np.arange(len(y)), np.arange(0, len(y), 3)])
    return X[rows], y[rows]


@pytest.mark.parametrize("name", list(PROBLEMS))
def test_primal_interior_point_agrees_with_cvxpy(name, make_blobs):
    _, exact, _, _, X_eval = fit_both(PrimalSVM, make_blobs, name)
    n, d, separation, params, weighted = PROBLEMS[name]
    X, y = make_blobs(n, d, separation=separation, seed=len(name))
    sw = np.random.default_rng(7).integers(0, 4, n).astype(float) if weighted else None
    model = PrimalSVM(solver="interior_point", **params).fit(X, y, sample_weight=sw)
    assert_array_equal(model.support_, exact.support_)
    assert relative_gap(model.decision_function(X_eval), exact.decision_function(X_eval)) <= 1e-3


LARGE_PROBLEMS = {
    # name: (n, d, separation, estimator parameters, sample weights?, duplicate rows?)
    "n=2000 overlapping": (2000, 8, 0.5, {}, False, False),
    "n=2400 cost_fn=20": (2400, 6, 0.8, {"cost_fn": 20.0, "P": 0.5}, False, False),
    "n=2000 sample weights": (2000, 10, 0.7, {"P": 2.0, "cost_fp": 3.0}, True, False),
    "n=2000 duplicated rows": (2000, 5, 0.6, {}, False, True),
    "n=2000 separable": (2000, 4, 4.0, {"P": 10.0}, False, False),
}


@pytest.mark.parametrize("name", list(LARGE_PROBLEMS))
def test_primal_interior_point_agrees_with_cvxpy_at_scale(name, make_blobs):
    """The linear-in-n solver solves eq. (6) as cvxpy does: same SVs, decisions to 1e-3."""
    n, d, separation, params, weighted, duplicated = LARGE_PROBLEMS[name]
    X, y = make_blobs(n, d, separation=separation, seed=n + d)
    if duplicated:
        X, y = _duplicated(X, y)
    sw = (np.random.default_rng(3).integers(0, 5, len(y)).astype(float) * 0.5
          if weighted else None)
    fast = PrimalSVM(solver="interior_point", **params).fit(X, y, sample_weight=sw)
    exact = PrimalSVM(solver="cvxpy", **params).fit(X, y, sample_weight=sw)
    X_eval = np.vstack([X, np.random.default_rng(4).normal(size=(300, d)) * 2.0])
    assert len(exact.support_) >= 3  # a real support set, not a trivial one
    assert_array_equal(fast.support_, exact.support_)
    assert relative_gap(fast.decision_function(X_eval), exact.decision_function(X_eval)) <= 1e-3
    assert_array_equal(fast.predict(X_eval), exact.predict(X_eval))
    if "separable" in name:  # hard margin: every training window outside the margin band
        assert np.all(y * fast.decision_function(X) >= 1 - 1e-6)


def test_primal_interior_point_splits_duplicate_duals_evenly(make_blobs):
    """a_i is not unique over identical rows; the interior point shares it as cvxpy does."""
    X, y = make_blobs(300, 3, separation=0.8, seed=21)
    X, y = np.vstack([X, X]), np.concatenate([y, y])  # row i + 300 repeats row i
    fast = PrimalSVM(solver="interior_point").fit(X, y)
    exact = PrimalSVM(solver="cvxpy").fit(X, y)
    a = np.zeros(600)
    a[fast.support_] = np.abs(fast.dual_coef_)
    margin = (a > 1e-6) & (a < 1 - 1e-6)  # C_i = 1: the duals that are not unique
    assert margin.sum() >= 2
    assert_allclose(a[:300], a[300:], atol=1e-6)
    assert_array_equal(fast.support_, exact.support_)


def test_primal_interior_point_is_deterministic(make_blobs):
    X, y = make_blobs(1500, 12, separation=0.5, seed=22)
    first = PrimalSVM(cost_fp=4.0, solver="interior_point").fit(X, y)
    second = PrimalSVM(cost_fp=4.0, solver="interior_point").fit(X.copy(), y.copy())
    assert first.intercept_ == second.intercept_
    assert_array_equal(first.coef_, second.coef_)
    assert_array_equal(first.support_, second.support_)
    assert_array_equal(first.dual_coef_, second.dual_coef_)
