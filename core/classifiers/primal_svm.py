"""Linear soft-margin SVM with per-sample costs (Stolt et al., Sec. III-E-2, eq. 6)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from core.classifiers import _svm
from core.classifiers._base import BinaryCostClassifier
from core.classifiers._svm_ipm import primal_ipm


class PrimalSVM(BinaryCostClassifier):
    """The primal SVM of S eq. (6): a linear classifier y(x) = wᵀx + b (S eq. 2).

    (w, b) minimise P Σ c_i ζ_i + ½‖w‖² subject to y_i(wᵀx_i + b) ≥ 1 − ζ_i and ζ_i ≥ 0,
    where c_i = ``cost_fp`` on negatives and ``cost_fn`` on positives, times
    ``sample_weight``; the bias b is not regularised.

    Solvers (all solve this same problem; see :mod:`core.classifiers._svm`):

    * ``"fast"`` (default): libsvm, ``sklearn.svm.SVC(kernel="linear", C=P)`` fitted with
      ``sample_weight=c``.
      libsvm solves the dual (S eq. 7 with k(x, z) = xᵀz) with the box 0 ≤ a_i ≤ P·c_i and
      an unregularised b, i.e. eq. (6) exactly; w = Σ a_i y_i x_i. Its SMO cost grows
      super-linearly in n. liblinear (``LinearSVC``) is not used: it penalises b like a
      weight, a different problem whose decisions differ by far more than 1e-3.
    * ``"interior_point"``: a primal-dual interior-point method on eq. (6) in numpy
      (:mod:`core.classifiers._svm_ipm`), O(n·D²) per iteration, so its cost grows linearly
      in n (far faster than libsvm when the classes overlap and n is large, slower on
      well-separated data); it stops at the cvxpy path's 1e-10 tolerances, and its duals
      a_i and b are post-processed exactly as cvxpy's (rounding, S eq. 9).
    * ``"cvxpy"``: eq. (6) as written, solved by cvxpy/Clarabel; a_i are the duals of the
      margin constraints and b is recomputed from them by the rule of S eq. (9), so all
      solvers pick the same b when it is not unique.

    All solve on windows centred by their mean (exact: eq. 6 is invariant under a shift of
    every x_i, which only moves b), so that offsets do not spoil the conditioning.

    Parameters
    ----------
    P : float
        Penalty on the weighted slack (S eq. 6), > 0.
    cost_fp, cost_fn : float
        Costs of a false positive and of a false negative (S eq. 1), > 0.
    solver : {"fast", "interior_point", "cvxpy"}
    tol : float
        libsvm's stopping tolerance (KKT violation) for ``solver="fast"``; its default
        1e-3 is too loose for decisions that agree with the exact solution to 1e-3. The
        other solvers stop at fixed 1e-10 tolerances.

    Attributes
    ----------
    coef_ : ndarray of shape (n_features,)
    intercept_ : float
    support_ : ndarray of int64
        Training rows, ascending, with a_i > 1e-6·P·c_i (:data:`core.classifiers._svm.SV_RTOL`).
    dual_coef_ : ndarray
        a_i·y_i of those rows.
    classes_ : ndarray of shape (2,)
    """

    kind: ClassVar[str] = "primal_svm"
    _exported: ClassVar[dict[str, str]] = {"coef": "coef_", "intercept": "intercept_"}

    def __init__(
        self,
        P: float = 1.0,
        cost_fp: float = 1.0,
        cost_fn: float = 1.0,
        solver: str = "fast",
        tol: float = 1e-5,
    ) -> None:
        self.P = P
        self.cost_fp = cost_fp
        self.cost_fn = cost_fn
        self.solver = solver
        self.tol = tol

    def fit(self, X: Any, y: Any, sample_weight: Any = None) -> PrimalSVM:
        """Solve S eq. (6) on windows ``X`` (n × D) with labels ``y``."""
        P, tol, solver, X, y_pm, costs, rows = _svm.prepare_fit(
            self, X, y, sample_weight, _svm.PRIMAL_SOLVERS)
        # Eq. (6) is translation invariant (b is free): solve on centred windows, which
        # conditions the linear kernel, and move the shift into b.
        center = X.mean(axis=0)
        X = X - center
        if solver == "fast":
            support, dual_coef, intercept = _svm.libsvm(X, y_pm, costs, P, tol, kernel="linear")
            coef = dual_coef @ X[support]
        else:
            bound = P * costs
            if solver == "interior_point":
                coef, _, a = primal_ipm(X, y_pm, bound)
                a = _svm.clean_duals(a, bound)
            else:
                coef, a = _svm.cvxpy_primal(X, y_pm, bound)
            intercept = _svm.intercept_eq9(X @ coef, y_pm, a, bound)
            support = np.flatnonzero(a > 0)
            dual_coef = (a * y_pm)[support]
        self.coef_ = np.asarray(coef, dtype=np.float64)
        self.intercept_ = float(intercept - self.coef_ @ center)
        self.support_ = rows[support].astype(np.int64)
        self.dual_coef_ = np.asarray(dual_coef, dtype=np.float64)
        return self
