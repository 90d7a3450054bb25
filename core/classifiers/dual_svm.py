"""Gaussian-kernel SVM from the dual problem (Stolt et al., Sec. III-E-2, eqs. 7–9)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from core.classifiers import _svm
from core.classifiers._base import BinaryCostClassifier, check_positive
from core.scoring import gaussian_kernel


class DualSVM(BinaryCostClassifier):
    """The dual SVM of S eqs. (7)–(9) with the Gaussian kernel k(x, z) = exp(−‖x − z‖²/l).

    a maximises Σ a_i − ½ Σ_ij a_i a_j y_i y_j k(x_i, x_j) subject to 0 ≤ a_i ≤ P·c_i and
    Σ a_i y_i = 0 (S eq. 7); y(x) = Σ_i a_i y_i k(x, x_i) + b (S eq. 8) over the support
    vectors, with b by S eq. (9): the mean of y_i − Σ_j a_j y_j k(x_i, x_j) over the margin
    support vectors 0 < a_i < P·c_i. When there is none (every support vector at its bound)
    b is not unique; both solvers then take the midpoint of the interval of optimal b
    (:func:`core.classifiers._svm.intercept_eq9`, libsvm's rule). c_i = ``cost_fp`` on
    negatives and ``cost_fn`` on positives, times ``sample_weight``.

    Solvers (both solve this same problem; see :mod:`core.classifiers._svm`):

    * ``"fast"`` (default): libsvm via ``sklearn.svm.SVC(kernel="rbf", gamma=1/l, C=P)``
      fitted with ``sample_weight=c`` (libsvm's bound C·sample_weight_i = P·c_i);
    * ``"cvxpy"``: eq. (7) as written, solved by cvxpy/Clarabel on the kernel matrix of
      :func:`core.scoring.gaussian_kernel`, wrapped with ``cp.psd_wrap``.

    Parameters
    ----------
    P : float
        Upper bound factor of the duals (S eq. 7), > 0.
    length_scale : float
        l of the kernel, > 0.
    cost_fp, cost_fn : float
        Costs of a false positive and of a false negative (S eq. 1), > 0.
    solver : {"fast", "cvxpy"}
    tol : float
        libsvm's stopping tolerance for ``solver="fast"``.

    Attributes
    ----------
    support_ : ndarray of int64
        Training rows, ascending, with a_i > 1e-6·P·c_i (:data:`core.classifiers._svm.SV_RTOL`).
    support_vectors_ : ndarray of shape (n_sv, n_features)
    dual_coef_ : ndarray of shape (n_sv,)
        a_i·y_i.
    intercept_ : float
    length_scale_ : float
    classes_ : ndarray of shape (2,)
    """

    kind: ClassVar[str] = "dual_svm"
    _exported: ClassVar[dict[str, str]] = {
        "support_vectors": "support_vectors_",
        "dual_coef": "dual_coef_",
        "intercept": "intercept_",
        "length_scale": "length_scale_",
    }

    def __init__(
        self,
        P: float = 1.0,
        length_scale: float = 1.0,
        cost_fp: float = 1.0,
        cost_fn: float = 1.0,
        solver: str = "fast",
        tol: float = 1e-5,
    ) -> None:
        self.P = P
        self.length_scale = length_scale
        self.cost_fp = cost_fp
        self.cost_fn = cost_fn
        self.solver = solver
        self.tol = tol

    def fit(self, X: Any, y: Any, sample_weight: Any = None) -> DualSVM:
        """Solve S eq. (7) on windows ``X`` (n × D) with labels ``y``; b by eq. (9)."""
        length_scale = check_positive("length_scale", self.length_scale)
        P, tol, solver, X, y_pm, costs, rows = _svm.prepare_fit(self, X, y, sample_weight)
        if solver == "fast":
            support, dual_coef, intercept = _svm.libsvm(
                X, y_pm, costs, P, tol, kernel="rbf", gamma=1.0 / length_scale
            )
        else:
            bound = P * costs
            K = gaussian_kernel(X, X, length_scale)
            a = _svm.cvxpy_dual(K, y_pm, bound)
            intercept = _svm.intercept_eq9(K @ (a * y_pm), y_pm, a, bound)
            support = np.flatnonzero(a > 0)
            dual_coef = (a * y_pm)[support]
        self.support_ = rows[support].astype(np.int64)
        self.support_vectors_ = X[support].copy()
        self.dual_coef_ = np.asarray(dual_coef, dtype=np.float64)
        self.intercept_ = float(intercept)
        self.length_scale_ = length_scale
        return self
