"""The classifiers of Transient, as binary scikit-learn estimators (SPEC §3).

========================  ==============  ============================================
class                     ``kind``        paper
========================  ==============  ============================================
:class:`LeastSquares`     ``ls``          Stolt et al. eqs. (2)–(5)
:class:`AdaBoostStumps`   ``boost``       Stolt et al. Sec. III-E-3 (discrete AdaBoost)
:class:`PrimalSVM`        ``primal_svm``  Stolt et al. eq. (6)
:class:`DualSVM`          ``dual_svm``    Stolt et al. eqs. (7)–(9), Gaussian kernel
:class:`ElmanRNN`         ``rnn``         Karlsson et al. eqs. (1)–(6)
========================  ==============  ============================================

All take ``fit(X, y, sample_weight=None)`` with windows ``X`` (n × D, flattened channel by
channel) and two classes; the positive class (the transient) is ``classes_[1]``, i.e. +1
for y in {−1, +1}. ``decision_function`` (> 0 ⇒ positive) is computed by
:func:`core.scoring.decision_scores` from ``export_params()``, exactly as the runtime does.
"""

from __future__ import annotations

from typing import Any

from core.classifiers._base import BinaryCostClassifier
from core.classifiers.boosting import AdaBoostStumps
from core.classifiers.dual_svm import DualSVM
from core.classifiers.least_squares import LeastSquares
from core.classifiers.primal_svm import PrimalSVM
from core.classifiers.rnn import ElmanRNN

__all__ = [
    "CLASSIFIERS",
    "AdaBoostStumps",
    "DualSVM",
    "ElmanRNN",
    "LeastSquares",
    "PrimalSVM",
    "make_classifier",
]

#: ``kind`` → estimator class; the kinds are those of :data:`core.scoring.KINDS`.
CLASSIFIERS: dict[str, type[BinaryCostClassifier]] = {
    cls.kind: cls for cls in (LeastSquares, AdaBoostStumps, PrimalSVM, DualSVM, ElmanRNN)
}


def make_classifier(kind: str, **params: Any) -> BinaryCostClassifier:
    """A new, unfitted estimator of ``kind`` ("ls", "boost", "primal_svm", "dual_svm", "rnn").

    ``params`` are its constructor parameters; an unknown kind is a ValueError, an unknown
    parameter a TypeError naming it.
    """
    try:
        cls = CLASSIFIERS[kind]
    except KeyError:
        raise ValueError(
            f"unknown classifier kind {kind!r}; known: {', '.join(CLASSIFIERS)}"
        ) from None
    valid = sorted(cls().get_params(deep=False))
    unknown = sorted(set(params) - set(valid))
    if unknown:
        raise TypeError(
            f"{cls.__name__} ({kind!r}) has no parameter(s) {', '.join(unknown)}; "
            f"valid: {', '.join(valid)}"
        )
    return cls(**params)
