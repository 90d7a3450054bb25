"""Training with hard-negative mining and seeds (S III-C), costs (S eqs. 1, 10), split."""

import numpy as np
import pytest

from core.classifiers import LeastSquares
from core.recordings import Dataset, Event, Recording
from core.training import (
    count_errors,
    initial_selection,
    j1,
    j2,
    seed_costs,
    split_by_group,
    train_with_mining,
    window_cost,
)
from core.windows import WindowSet


def test_costs_follow_the_paper():
    assert window_cost(fp=3, fn=2, cost_fp=10.0, cost_fn=1.0) == 32.0  # eq. (1)
    assert j1(5.0, npost=10, p1=0.09) == pytest.approx(5.0 + 9.0)  # eq. (10)
    assert j2(5.0, npre=10, p2=0.5) == pytest.approx(10.0)  # III-F-3


def dataset(groups: int, per_group: int) -> Dataset:
    recs = [
        Recording(f"g{g}_r{r}", np.zeros((20, 1)), ("x",), 250.0, f"g{g}", (Event("snap", 5),))
        for g in range(groups)
        for r in range(per_group)
    ]
    return Dataset(tuple(recs))


def test_split_by_group_never_shares_a_group_and_is_seeded():
    ds = dataset(12, 3)
    train, val = split_by_group(ds, 0.5, seed=3)
    assert not set(train.groups) & set(val.groups)
    assert len(val.groups) == 6 and len(train) + len(val) == 36
    again_train, _ = split_by_group(ds, 0.5, seed=3)
    assert [r.name for r in again_train] == [r.name for r in train]
    assert len(split_by_group(ds, 0.1, seed=0)[1].groups) == 1  # at least one group
    with pytest.raises(ValueError, match="2 groups"):
        split_by_group(dataset(1, 4), 0.5, seed=0)


def mining_problem(seed: int = 0) -> WindowSet:
    """Easy background far away, a few hard negatives close to the positives."""
    rng = np.random.default_rng(seed)
    X, y, rec = [], [], []
    for k in range(6):
        X.append(rng.normal([2.0, 2.0], 0.2, size=(1, 2)))
        y.append([1])
        X.append(rng.normal([-2.0, -2.0], 0.5, size=(60, 2)))
        y.append([-1] * 60)
        X.append(rng.normal([1.2, 1.2], 0.1, size=(2, 2)))  # hard negatives
        y.append([-1] * 2)
        rec.append([k] * 63)
    X = np.concatenate(X)
    return WindowSet(X, np.concatenate(y), np.concatenate(rec), np.arange(len(X)))


def test_initial_selection_is_positives_plus_n_background_per_recording():
    ws = mining_problem()
    sel = initial_selection(ws, 20, np.random.default_rng(1))
    assert sel[ws.y == 1].all()
    for k in range(6):
        assert (sel & (ws.recording == k) & (ws.y == -1)).sum() == 20
    again = initial_selection(ws, 20, np.random.default_rng(1))
    assert np.array_equal(sel, again)
    assert initial_selection(ws, 1000, np.random.default_rng(1)).all()  # fewer than N: all


def test_mining_adds_the_misclassified_background_and_retrains():
    ws = mining_problem()
    hard = np.flatnonzero((ws.y == -1) & (ws.X[:, 0] > 0))
    # one training on the initial selection misclassifies hard negatives …
    only_once, trace1 = train_with_mining(LeastSquares(), ws, seed=4, mining_iterations=1)
    assert trace1.trainings == 1
    assert (only_once.decision_function(ws.X[hard]) > 0).any()
    # … mining adds them and retrains until none is new
    mined, trace = train_with_mining(LeastSquares(), ws, seed=4, mining_iterations=10)
    assert trace.trainings > 1 and trace.n_selected > trace1.n_selected
    _, fp_once, _, _ = count_errors(ws.y, only_once.decision_function(ws.X))
    _, fp_mined, _, _ = count_errors(ws.y, mined.decision_function(ws.X))
    assert fp_mined < fp_once


def test_seed_costs_one_per_seed_and_deterministic():
    train, val = mining_problem(0), mining_problem(1)
    costs = seed_costs(LeastSquares(), train, val, [1, 2, 3], cost_fp=1.0, cost_fn=1.0)
    assert len(costs) == 3 and all(c >= 0 for c in costs)
    assert costs == seed_costs(LeastSquares(), train, val, [1, 2, 3], cost_fp=1.0, cost_fn=1.0)


def test_mining_needs_both_classes():
    ws = mining_problem()
    only_background = ws.subset(ws.y == -1)
    with pytest.raises(ValueError, match="both positives and background"):
        train_with_mining(LeastSquares(), only_background, seed=0)
