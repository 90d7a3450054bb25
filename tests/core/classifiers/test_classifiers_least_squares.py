"""LeastSquares: the closed form of Stolt et al. eq. (5), with a bias and per-sample costs."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from core.classifiers import LeastSquares


def closed_form(X: np.ndarray, y: np.ndarray, c: np.ndarray) -> np.ndarray:
    """ŵ = (X̃ᵀCX̃)⁻¹X̃ᵀCY with X̃ = [X, 1], by the normal equations, as S eq. (5) is written."""
    Xt = np.hstack([X, np.ones((X.shape[0], 1))])
    return np.linalg.solve(Xt.T @ (c[:, None] * Xt), Xt.T @ (c * y))


def test_equals_closed_form_on_weighted_data(make_blobs):
    X, y = make_blobs(120, 6, separation=0.8, seed=3)
    sw = np.random.default_rng(4).uniform(0.1, 3.0, y.shape[0])
    model = LeastSquares(cost_fp=2.5, cost_fn=0.7).fit(X, y, sample_weight=sw)
    c = np.where(y < 0, 2.5, 0.7) * sw
    expected = closed_form(X, y.astype(float), c)
    assert_allclose(model.coef_, expected[:-1], rtol=1e-8, atol=1e-10)
    assert_allclose(model.intercept_, expected[-1], rtol=1e-8, atol=1e-10)
    # the runtime score is wᵀx + b with exactly these parameters
    assert_allclose(model.decision_function(X), X @ expected[:-1] + expected[-1], rtol=1e-8,
                    atol=1e-10)


def test_singular_normal_equations_give_the_minimum_norm_solution(make_blobs):
    X, y = make_blobs(50, 3, seed=1)
    X = np.hstack([X, X[:, :1]])  # a repeated channel: X̃ᵀCX̃ is singular
    model = LeastSquares(cost_fp=3.0).fit(X, y)
    c = np.where(y < 0, 3.0, 1.0)
    Xt = np.hstack([X, np.ones((X.shape[0], 1))]) * np.sqrt(c)[:, None]
    expected = np.linalg.pinv(Xt) @ (np.sqrt(c) * y)
    assert_allclose(np.append(model.coef_, model.intercept_), expected, rtol=1e-8, atol=1e-10)
    assert_allclose(model.coef_[0], model.coef_[-1], rtol=1e-8)  # the weight is shared


def test_zero_weight_equals_removing_the_sample(make_blobs):
    X, y = make_blobs(60, 4, seed=2)
    sw = np.ones(y.shape[0])
    sw[::5] = 0.0
    weighted = LeastSquares().fit(X, y, sample_weight=sw)
    removed = LeastSquares().fit(X[sw > 0], y[sw > 0])
    assert_allclose(weighted.coef_, removed.coef_, rtol=1e-10, atol=1e-12)
    assert_allclose(weighted.intercept_, removed.intercept_, rtol=1e-10, atol=1e-12)
