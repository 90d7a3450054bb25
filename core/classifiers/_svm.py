"""Solvers shared by the primal and dual SVMs (Stolt et al., eqs. 6–9).

Both SVMs solve the soft-margin problem with per-sample box bounds C_i = P·c_i:

    primal (S eq. 6):  min P Σ c_i ζ_i + ½‖w‖²  s.t. y_i(wᵀφ(x_i) + b) ≥ 1 − ζ_i, ζ_i ≥ 0
    dual   (S eq. 7):  max Σ a_i − ½ Σ_ij a_i a_j y_i y_j k(x_i, x_j)
                       s.t. 0 ≤ a_i ≤ P·c_i, Σ a_i y_i = 0

with the bias b unregularised. Interchangeable solvers:

* libsvm through :class:`sklearn.svm.SVC` with ``C=P`` and ``sample_weight=c`` (libsvm's
  bound is C·sample_weight_i = P·c_i, and it leaves b out of the regulariser, so it solves
  exactly eqs. 6/7; liblinear regularises b and does not): ``"fast"``;
* for the primal SVM only, ``"interior_point"``: a primal-dual interior-point method on eq. (6)
  whose cost is linear in n (:mod:`core.classifiers._svm_ipm`); its duals are rounded and
  b is recomputed exactly as for cvxpy;
* ``"cvxpy"``: the formulation as written, solved by Clarabel with tight tolerances.

Conventions shared by all, so their results are comparable sample by sample:

* samples with c_i = 0 are removed first (their a_i is bounded by 0 and their ζ_i is free,
  so they cannot change the solution), and indices are mapped back to the caller's rows;
* a *support vector* is a sample with a_i > ``SV_RTOL``·C_i; libsvm's own active set is
  exact (a_i is 0 or set exactly to a bound), the interior-point duals of cvxpy and of
  :mod:`core.classifiers._svm_ipm` are rounded with this tolerance: a_i ≤ SV_RTOL·C_i → 0,
  a_i ≥ (1 − SV_RTOL)·C_i → C_i;
* b by S eq. (9): the mean of y_i − Σ_j a_j y_j k(x_i, x_j) over the margin support
  vectors 0 < a_i < C_i; when there are none, b is not unique and all take the midpoint of
  the interval of optimal b allowed by the KKT conditions (libsvm's rule, see
  :func:`intercept_eq9`).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from ._base import check_positive

#: Relative tolerance on a_i / C_i that defines support vectors and bound support vectors.
SV_RTOL = 1e-6

SOLVERS = ("fast", "cvxpy")
#: The primal SVM also has a numpy interior point whose cost is linear in n.
PRIMAL_SOLVERS = ("fast", "interior_point", "cvxpy")

#: Clarabel settings for the exact path (its defaults are 1e-8).
_CLARABEL = {
    "tol_gap_abs": 1e-10,
    "tol_gap_rel": 1e-10,
    "tol_feas": 1e-10,
    "max_iter": 500,
}


def prepare_fit(
    estimator: Any, X: Any, y: Any, sample_weight: Any, solvers: tuple[str, ...] = SOLVERS
):
    """The checks both SVMs start with: P, tol and the solver (one of ``solvers``), then the
    training data with zero-cost rows dropped (they cannot change the optimum of eq. 6 or 7).

    Returns ``(P, tol, solver, X, y_pm, costs, rows)``; ``rows`` maps back to the
    caller's sample indices.
    """
    P = check_positive("P", estimator.P)
    tol = check_positive("tol", estimator.tol)
    solver = check_solver(estimator.solver, solvers)
    X, y_pm, costs, _ = estimator._validate_training_data(X, y, sample_weight)
    rows = np.flatnonzero(costs > 0)
    return P, tol, solver, X[rows], y_pm[rows], costs[rows], rows


def check_solver(solver: Any, solvers: tuple[str, ...] = SOLVERS) -> str:
    """``solver`` if it is one of ``solvers``, else a ValueError."""
    if solver not in solvers:
        raise ValueError(f"solver must be one of {solvers}, got {solver!r}")
    return solver


def intercept_eq9(g: np.ndarray, y_pm: np.ndarray, a: np.ndarray, bound: np.ndarray) -> float:
    """b of S eq. (9) from g_i = Σ_j a_j y_j k(x_i, x_j) and cleaned duals ``a``.

    b = mean over M = {i : 0 < a_i < C_i} of (y_i − g_i). When M is empty, every b in
    [lb, ub] is optimal, with lb = max(y_i − g_i) over {y_i = +1, a_i = 0} ∪
    {y_i = −1, a_i = C_i} and ub = min(y_i − g_i) over {y_i = +1, a_i = C_i} ∪
    {y_i = −1, a_i = 0}; the midpoint (lb + ub)/2 is taken, or the finite end when the
    other set is empty.
    """
    r = y_pm - g
    free = (a > 0) & (a < bound)
    if np.any(free):
        return float(r[free].mean())
    at_zero, at_bound = a <= 0, a >= bound
    pos = y_pm > 0
    lower = r[(pos & at_zero) | (~pos & at_bound)]
    upper = r[(pos & at_bound) | (~pos & at_zero)]
    ends = [v for v in (lower.max() if lower.size else None,
                        upper.min() if upper.size else None) if v is not None]
    return float(np.mean(ends)) if ends else 0.0


def clean_duals(a: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """Round interior-point duals to the active set: ≤ SV_RTOL·C → 0, ≥ (1−SV_RTOL)·C → C."""
    a = np.clip(a, 0.0, bound)
    a = np.where(a <= SV_RTOL * bound, 0.0, a)
    return np.where(a >= (1.0 - SV_RTOL) * bound, bound, a)


def _solve(problem: Any) -> None:
    """Solve a cvxpy problem with Clarabel at tight tolerances; raise unless optimal."""
    import cvxpy as cp

    problem.solve(solver=cp.CLARABEL, **_CLARABEL)
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise RuntimeError(f"cvxpy/Clarabel did not solve the SVM problem: {problem.status}")
    if problem.status == cp.OPTIMAL_INACCURATE:
        warnings.warn("cvxpy/Clarabel: SVM solution is inaccurate", RuntimeWarning, stacklevel=3)


def cvxpy_primal(
    X: np.ndarray, y_pm: np.ndarray, bound: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """S eq. (6) as written, in cvxpy: returns (w, a) with a the constraint duals (cleaned)."""
    import cvxpy as cp

    n, d = X.shape
    w, b, zeta = cp.Variable(d), cp.Variable(), cp.Variable(n)
    margin = cp.multiply(y_pm, X @ w + b) >= 1 - zeta
    problem = cp.Problem(
        cp.Minimize(bound @ zeta + 0.5 * cp.sum_squares(w)), [margin, zeta >= 0]
    )
    _solve(problem)
    return np.asarray(w.value, dtype=np.float64), clean_duals(np.asarray(margin.dual_value), bound)


def cvxpy_dual(K: np.ndarray, y_pm: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """S eq. (7) as written, in cvxpy (as the equivalent minimisation); returns cleaned a."""
    import cvxpy as cp

    n = K.shape[0]
    Q = cp.psd_wrap(K * np.outer(y_pm, y_pm))  # PSD: a Gram matrix of a PD kernel
    a = cp.Variable(n)
    problem = cp.Problem(
        cp.Minimize(0.5 * cp.quad_form(a, Q) - cp.sum(a)),
        [a >= 0, a <= bound, y_pm @ a == 0],
    )
    _solve(problem)
    return clean_duals(np.asarray(a.value, dtype=np.float64), bound)


def libsvm(
    X: np.ndarray,
    y_pm: np.ndarray,
    costs: np.ndarray,
    P: float,
    tol: float,
    **kernel: Any,
) -> tuple[np.ndarray, np.ndarray, float]:
    """libsvm (sklearn SVC) on eq. (7) with C_i = P·c_i: (support indices, a_i y_i, b).

    Support vectors in ascending row order; signs for decision > 0 ⇔ y = +1. b is
    libsvm's, which is S eq. (9), with the midpoint rule of :func:`intercept_eq9` when no
    margin support vector exists.
    """
    from sklearn.svm import SVC

    svc = SVC(C=P, tol=tol, shrinking=True, cache_size=200, max_iter=-1, **kernel)
    svc.fit(X, y_pm, sample_weight=costs)
    order = np.argsort(svc.support_)  # libsvm groups them by class; ascending rows instead
    return (svc.support_[order].astype(np.int64), svc.dual_coef_[0][order].copy(),
            float(svc.intercept_[0]))
