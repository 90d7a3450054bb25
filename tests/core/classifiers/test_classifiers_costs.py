"""The costs of S eq. (1) steer every classifier: a dearer false positive gives fewer of them."""

from __future__ import annotations

import pytest

from core.classifiers import make_classifier

KINDS = {
    "ls": {},
    "boost": {},
    "primal_svm": {},
    "dual_svm": {"length_scale": 8.0},
    "rnn": {"n_channels": 1, "max_epochs": 300},
}


@pytest.mark.parametrize("kind", list(KINDS))
def test_raising_cost_fp_trades_false_positives_for_false_negatives(kind, make_blobs, errors):
    X, y = make_blobs(300, 4, separation=0.8, pos_fraction=0.3, seed=0)  # overlapping classes
    X_val, y_val = make_blobs(2000, 4, separation=0.8, pos_fraction=0.3, seed=1)
    fitted = {
        cost: make_classifier(kind, cost_fp=cost, **KINDS[kind]).fit(X, y) for cost in (1.0, 5.0)
    }
    (fp_cheap, fn_cheap), (fp_dear, fn_dear) = (
        errors(y_val, fitted[cost].predict(X_val)) for cost in (1.0, 5.0)
    )
    assert fp_dear < 0.7 * fp_cheap, (fp_cheap, fp_dear)
    assert fn_dear > fn_cheap
    # and on the training windows themselves
    assert errors(y, fitted[5.0].predict(X))[0] < errors(y, fitted[1.0].predict(X))[0]


@pytest.mark.parametrize("kind", list(KINDS))
def test_raising_cost_fn_gives_fewer_false_negatives(kind, make_blobs, errors):
    X, y = make_blobs(300, 4, separation=0.8, pos_fraction=0.3, seed=2)
    X_val, y_val = make_blobs(2000, 4, separation=0.8, pos_fraction=0.3, seed=3)
    fn = [errors(y_val, make_classifier(kind, cost_fn=cost, **KINDS[kind]).fit(X, y)
                 .predict(X_val))[1] for cost in (1.0, 5.0)]
    assert fn[1] < 0.7 * fn[0], fn
