"""Decision functions of every classifier kind, from exported parameters, in numpy alone.

The estimators in :mod:`core.classifiers` and the runtime :mod:`core.runtime` both score
through :func:`decision_scores`, so what is evaluated in training is what ships in a bundle.
Rows of ``X`` are windows flattened channel by channel (SPEC §3): for C channels and
L = npre+1+npost samples, ``X[:, k*L:(k+1)*L]`` is channel k's samples. A score > 0 means
"transient" (S eq. 2 and 8; for the RNN, ŷ1 > 0.5 in K eq. 4).
"""

from __future__ import annotations

from .runtime import (  # the decision functions live in the runtime the bundles ship
    KINDS,
    Params,
    decision_scores,
    elman_logits,
    elman_scores,
    gaussian_kernel,
    kernel_scores,
    linear_scores,
    stump_scores,
)

__all__ = ["KINDS", "Params", "decision_scores", "elman_logits", "elman_scores",
           "gaussian_kernel", "kernel_scores", "linear_scores", "stump_scores"]
