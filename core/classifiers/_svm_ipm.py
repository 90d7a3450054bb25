"""The primal SVM of S eq. (6) by a primal-dual interior-point method whose cost is linear in n.

Eq. (6) with box bounds C_i = P·c_i, written with slacks s_i of the margin constraints:

    min ½‖w‖² + Σ C_i ζ_i   s.t.  y_i(wᵀx_i + b) + ζ_i − 1 = s_i,  s_i ≥ 0,  ζ_i ≥ 0,

has the Lagrangian duals a_i ≥ 0 (margin constraints, the a_i of S eq. 7) and ν_i ≥ 0
(ζ_i ≥ 0), and its KKT conditions are

    w = Σ a_i y_i x_i,   Σ a_i y_i = 0,   a_i + ν_i = C_i,
    s_i = y_i(wᵀx_i + b) + ζ_i − 1,   a_i s_i = 0,   ν_i ζ_i = 0.

The method (Mehrotra's predictor-corrector, as for SVMs in Ferris & Munson, "Interior-point
methods for massive support vector machines", SIAM J. Optim. 13, 2002) follows the central
path a_i s_i = ν_i ζ_i = μ → 0. Eliminating Δa, Δs, Δζ, Δν from each Newton system leaves
one (D+1)×(D+1) system in (Δw, Δb),

    (diag(1, …, 1, 0) + X̂ᵀ Θ X̂) [Δw; Δb] = rhs,   X̂ = [X, 1],  Θ_i = 1/(ζ_i/ν_i + s_i/a_i),

so one iteration costs O(n·D²) (forming X̂ᵀΘX̂) plus O(D³), and the number of iterations
hardly depends on n: the fit is linear in n, where libsvm's dual SMO is super-linear.

Why it reaches the optimum of eq. (6) (proof sketch): eq. (6) is a convex QP with a
non-empty, bounded-below feasible set, so the KKT conditions above are necessary and
sufficient; the iterates keep a, s, ζ, ν > 0 and stop only when the residuals of every KKT
equality and the duality gap Σ(a_i s_i + ν_i ζ_i) are below ``1e-10`` relative (the
Clarabel tolerances of the cvxpy path), i.e. at the optimum of eq. (6) to that accuracy.
w is unique (the objective is strictly convex in w); where the a_i are not unique
(duplicated rows), a path-following method tends to the analytic centre of the optimal
face, as Clarabel's does, so both split the duals of identical rows evenly and agree on
the support set.
"""

from __future__ import annotations

import warnings

import numpy as np
from threadpoolctl import threadpool_limits

#: Relative tolerance on the KKT residuals and on the duality gap (as the cvxpy path's).
IPM_TOL = 1e-10
MAX_ITER = 200
_STEP_TO_BOUNDARY = 0.99


def _step_length(v: np.ndarray, dv: np.ndarray) -> float:
    """Largest α ≤ 1 with v + α·dv ≥ 0 (v > 0)."""
    negative = dv < 0
    if not np.any(negative):
        return 1.0
    return float(min(1.0, np.min(-v[negative] / dv[negative])))


class _State:
    """The iterate (w, b, ζ, s, a, ν) of the interior-point method."""

    def __init__(self, d: int, bound: np.ndarray) -> None:
        n = bound.shape[0]
        self.w, self.b = np.zeros(d), 0.0
        self.zeta, self.s = np.ones(n), np.ones(n)
        self.a, self.nu = 0.5 * bound, 0.5 * bound


def _residuals(X: np.ndarray, y: np.ndarray, bound: np.ndarray, st: _State):
    """KKT equality residuals (r_w, r_b, r_C, r_s) at the iterate."""
    r_w = st.w - X.T @ (st.a * y)
    r_b = float(y @ st.a)
    r_c = st.a + st.nu - bound
    r_s = y * (X @ st.w + st.b) + st.zeta - 1.0 - st.s
    return r_w, r_b, r_c, r_s


def _direction(X, y, theta, system, res, r_as, r_nz, st):
    """Newton direction for complementarity targets a∘s = −r_as + a∘s, ν∘ζ likewise.

    Solves the reduced (D+1) system ``system`` and recovers the
    eliminated components; see the module docstring.
    """
    r_w, r_b, r_c, r_s = res
    g = -r_s - (-r_nz + st.zeta * r_c) / st.nu - r_as / st.a
    tg = theta * g
    rhs = np.concatenate([-r_w + X.T @ (y * tg), [float(y @ tg) + r_b]])
    v = np.linalg.solve(system, rhs)
    dw, db = v[:-1], float(v[-1])
    da = theta * (g - y * (X @ dw + db))
    ds = (-r_as - st.s * da) / st.a
    dnu = -r_c - da
    dzeta = (-r_nz - st.zeta * dnu) / st.nu
    return dw, db, dzeta, ds, da, dnu


def _max_step(st: _State, step) -> float:
    _, _, dzeta, ds, da, dnu = step
    return min(_step_length(st.zeta, dzeta), _step_length(st.s, ds),
               _step_length(st.a, da), _step_length(st.nu, dnu))


def _converged(res, st: _State, bound: np.ndarray) -> bool:
    r_w, r_b, r_c, r_s = res
    scale_c = max(1.0, float(bound.max()))
    feasible = (np.max(np.abs(r_s)) <= IPM_TOL * (1.0 + float(np.abs(st.w).sum()))
                and np.max(np.abs(r_w)) <= IPM_TOL * (1.0 + float(np.abs(st.w).max()))
                and abs(r_b) <= IPM_TOL * scale_c * max(1, len(bound)) ** 0.5
                and np.max(np.abs(r_c)) <= IPM_TOL * scale_c)
    gap = float(st.a @ st.s + st.nu @ st.zeta)
    objective = 0.5 * float(st.w @ st.w) + float(bound @ st.zeta)
    return feasible and gap <= IPM_TOL * max(1.0, abs(objective))


def primal_ipm(
    X: np.ndarray, y_pm: np.ndarray, bound: np.ndarray
) -> tuple[np.ndarray, float, np.ndarray]:
    """Solve S eq. (6) with bounds C_i = ``bound``; returns (w, b, a) with a the raw duals.

    ``X`` should be centred (eq. 6 is shift invariant; centring keeps b small and the
    reduced system well scaled). Warns when MAX_ITER is reached before the tolerances.
    """
    # One BLAS thread: the products are n × (D+1) with D at most a few hundred, where
    # threads gain little and, on a loaded machine, spin-wait for 10–50× longer; one thread
    # also makes the fit bit-for-bit independent of the machine's core count.
    with threadpool_limits(limits=1, user_api="blas"):
        return _iterate(X, y_pm, bound)


def _iterate(
    X: np.ndarray, y_pm: np.ndarray, bound: np.ndarray
) -> tuple[np.ndarray, float, np.ndarray]:
    """Mehrotra predictor-corrector iterations from the start of :class:`_State`."""
    n, d = X.shape
    X1 = np.hstack([X, np.ones((n, 1))])
    eye = np.eye(d + 1)
    eye[d, d] = 0.0
    st = _State(d, bound)
    for _ in range(MAX_ITER):
        res = _residuals(X, y_pm, bound, st)
        if _converged(res, st, bound):
            return st.w, st.b, st.a
        theta = 1.0 / (st.zeta / st.nu + st.s / st.a)
        system = eye + (X1 * theta[:, None]).T @ X1
        mu = float(st.a @ st.s + st.nu @ st.zeta) / (2 * n)
        # predictor (affine scaling), then Mehrotra's centring-corrector
        aff = _direction(X, y_pm, theta, system, res, st.a * st.s, st.nu * st.zeta, st)
        alpha = _max_step(st, aff)
        _, _, dz, ds, da, dn = aff
        mu_aff = float((st.a + alpha * da) @ (st.s + alpha * ds)
                       + (st.nu + alpha * dn) @ (st.zeta + alpha * dz)) / (2 * n)
        sigma = (mu_aff / mu) ** 3
        r_as = st.a * st.s + da * ds - sigma * mu
        r_nz = st.nu * st.zeta + dn * dz - sigma * mu
        step = _direction(X, y_pm, theta, system, res, r_as, r_nz, st)
        alpha = min(1.0, _STEP_TO_BOUNDARY * _max_step(st, step))
        _take(st, step, alpha)
    warnings.warn("primal SVM interior point: iteration limit reached before 1e-10",
                  RuntimeWarning, stacklevel=3)
    return st.w, st.b, st.a


def _take(st: _State, step, alpha: float) -> None:
    dw, db, dzeta, ds, da, dnu = step
    st.w = st.w + alpha * dw
    st.b += alpha * db
    st.zeta = st.zeta + alpha * dzeta
    st.s = st.s + alpha * ds
    st.a = st.a + alpha * da
    st.nu = st.nu + alpha * dnu
