"""Decision functions of every classifier kind, from exported parameters, in numpy alone.

The estimators in :mod:`core.classifiers` and the runtime :mod:`core.runtime` both score
through :func:`decision_scores`, so what is evaluated in training is what ships in a bundle.
Rows of ``X`` are windows flattened channel by channel (SPEC §3): for C channels and
L = npre+1+npost samples, ``X[:, k*L:(k+1)*L]`` is channel k's samples. A score > 0 means
"transient" (S eq. 2 and 8; for the RNN, ŷ1 > 0.5 in K eq. 4).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

Params = Mapping[str, np.ndarray]

KINDS = ("ls", "boost", "primal_svm", "dual_svm", "rnn")


def linear_scores(params: Params, X: np.ndarray) -> np.ndarray:
    """y(x) = wᵀx + b (S eq. 2), for LS (eq. 5) and the primal SVM (eq. 6)."""
    return X @ params["coef"] + params["intercept"]


def stump_scores(params: Params, X: np.ndarray) -> np.ndarray:
    """Σ_m α_m h_m(x), h_m(x) = s_m if x[f_m] > θ_m else −s_m (discrete AdaBoost, S III-E-3)."""
    above = X[:, params["feature"]] > params["threshold"]
    votes = np.where(above, 1.0, -1.0) * params["polarity"]
    return votes @ params["alpha"]


def gaussian_kernel(A: np.ndarray, B: np.ndarray, length_scale: float) -> np.ndarray:
    """k(x, z) = exp(−‖x − z‖² / l), the kernel of S Sec. III-E-2, for all row pairs."""
    sq = (A * A).sum(axis=1)[:, None] + (B * B).sum(axis=1)[None, :] - 2.0 * (A @ B.T)
    np.maximum(sq, 0.0, out=sq)
    return np.exp(-sq / length_scale)


def kernel_scores(params: Params, X: np.ndarray) -> np.ndarray:
    """y(x) = Σ_i α_i y_i k(x, x_i) + b over the support vectors (S eq. 8)."""
    K = gaussian_kernel(X, params["support_vectors"], float(params["length_scale"]))
    return K @ params["dual_coef"] + params["intercept"]


def elman_logits(params: Params, X: np.ndarray) -> np.ndarray:
    """Output o(T) of the Elman RNN (K eqs. 1–3) for flattened windows; shape (n, 2).

    h(1) = tanh(b + U x(1)); h(t) = tanh(b + W h(t−1) + U x(t)); o(T) = c + V h(T).
    """
    U, W, b = params["U"], params["W"], params["b"]
    n_channels = U.shape[1]
    n_steps = X.shape[1] // n_channels
    if n_steps < 1 or n_steps * n_channels != X.shape[1]:
        raise ValueError(f"windows of {X.shape[1]} values do not split into {n_channels} channels")
    seq = X.reshape(X.shape[0], n_channels, n_steps)  # (n, C, L); explicit L: n may be 0
    inputs = np.einsum("ncl,hc->lnh", seq, U) + b  # U x(t) + b for every t at once
    h = np.tanh(inputs[0])
    for t in range(1, inputs.shape[0]):
        # einsum, not BLAS: for tall-skinny (n × nch)·(nch × nch) products it is ~8× faster
        h = np.tanh(inputs[t] + np.einsum("nk,hk->nh", h, W))
    return h @ params["V"].T + params["c"]


def elman_scores(params: Params, X: np.ndarray) -> np.ndarray:
    """o1 − o2: the log-odds of ŷ1 against ŷ2 (K eq. 4); > 0 exactly when ŷ1 > 0.5."""
    logits = elman_logits(params, X)
    return logits[:, 0] - logits[:, 1]


_SCORERS: dict[str, Callable[[Params, np.ndarray], np.ndarray]] = {
    "ls": linear_scores,
    "primal_svm": linear_scores,
    "boost": stump_scores,
    "dual_svm": kernel_scores,
    "rnn": elman_scores,
}


def decision_scores(kind: str, params: Params, X: np.ndarray) -> np.ndarray:
    """Scores of the windows ``X`` (n × D) for a classifier of ``kind`` with ``params``."""
    try:
        scorer = _SCORERS[kind]
    except KeyError:
        raise ValueError(f"unknown classifier kind {kind!r}; known: {', '.join(KINDS)}") from None
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2:
        raise ValueError(f"windows must be 2-D (n × D), got shape {X.shape}")
    return np.asarray(scorer(params, X), dtype=np.float64)
