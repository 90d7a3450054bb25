"""AdaBoostStumps against scikit-learn's AdaBoostClassifier (SAMME).

For two classes SAMME is discrete AdaBoost: its estimator weight is ln((1−ε)/ε) = 2α, and
its reweighting w_i·exp(2α·[miss]) equals w_i·exp(−α y_i h_i) after normalisation. Its
binary decision_function is 2·Σ_m(2α_m h_m)/Σ_m(2α_m) = 2·F(x)/Σ_m α_m, where
F = Σ α_m h_m is ours. So with the same weak learners: same predictions and
sklearn.decision_function == 2·F/Σα exactly.

The weak learner must be the same, though. S (III-E-3) picks the stump of least weighted
error, and so does AdaBoostStumps. DecisionTreeClassifier(max_depth=1) picks the split of
least weighted *Gini impurity*, which is usually a different stump after a round or two. So
the exact comparison plugs a brute-force least-error stump into sklearn's booster; the
comparison with DecisionTreeClassifier runs on data where both criteria coincide in every
round, which the test asserts stump by stump before comparing the ensembles.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.ensemble import AdaBoostClassifier
from sklearn.tree import DecisionTreeClassifier

from core.classifiers import AdaBoostStumps
from core.scoring import stump_scores


class LeastErrorStump(ClassifierMixin, BaseEstimator):
    """Reference weak learner: every feature, midpoint threshold and polarity, by loops."""

    def fit(self, X, y, sample_weight=None):
        self.classes_ = np.unique(y)
        w = np.ones(len(y)) if sample_weight is None else np.asarray(sample_weight, float)
        target = np.where(y == self.classes_[1], 1, -1)
        best = (np.inf, 0, 0.0, 1)
        for f in range(X.shape[1]):
            values = np.unique(X[:, f])
            for lo, hi in itertools.pairwise(values):
                threshold = (lo + hi) / 2
                for polarity in (1, -1):
                    h = np.where(X[:, f] > threshold, polarity, -polarity)
                    err = w[h != target].sum()
                    if err < best[0]:
                        best = (err, f, threshold, polarity)
        _, self.feature_, self.threshold_, self.polarity_ = best
        return self

    def predict(self, X):
        h = np.where(X[:, self.feature_] > self.threshold_, self.polarity_, -self.polarity_)
        return self.classes_[(h > 0).astype(int)]


def sklearn_stump(tree: DecisionTreeClassifier) -> tuple[int, float]:
    assert tree.tree_.node_count == 3, "a depth-1 tree that did not split"
    return int(tree.tree_.feature[0]), float(tree.tree_.threshold[0])


def assert_same_ensemble(ours: AdaBoostStumps, sk: AdaBoostClassifier, X: np.ndarray) -> None:
    assert_allclose(sk.estimator_weights_[: len(sk.estimators_)], 2.0 * ours.alpha_, rtol=1e-9)
    assert_array_equal(sk.predict(X), ours.predict(X))
    F = ours.decision_function(X)
    assert_allclose(sk.decision_function(X), 2.0 * F / ours.alpha_.sum(), rtol=1e-9, atol=1e-12)


def weighted_blobs(make_blobs, n, d, separation, seed):
    X, y = make_blobs(n, d, separation=separation, pos_fraction=0.5, seed=seed)
    sw = np.random.default_rng(seed + 100).uniform(0.5, 2.0, n)
    return X, y, sw


@pytest.mark.parametrize(
    ("n", "d", "separation", "cost_fp", "seed"),
    [(80, 3, 1.0, 1.0, 0), (120, 4, 0.6, 1.0, 1), (100, 2, 1.0, 3.0, 2)],
)
def test_equals_sklearn_samme_with_a_least_error_stump(make_blobs, n, d, separation, cost_fp,
                                                       seed):
    X, y, sw = weighted_blobs(make_blobs, n, d, separation, seed)  # continuous: no ties
    ours = AdaBoostStumps(n_rounds=50, cost_fp=cost_fp).fit(X, y, sample_weight=sw)
    costs = np.where(y < 0, cost_fp, 1.0) * sw  # initial weights from the costs
    sk = AdaBoostClassifier(estimator=LeastErrorStump(), n_estimators=50, random_state=0)
    sk.fit(X, y, sample_weight=costs)
    assert len(ours.alpha_) == len(sk.estimators_) == 50
    assert [(e.feature_, e.threshold_, e.polarity_) for e in sk.estimators_] == list(
        zip(ours.feature_, ours.threshold_, ours.polarity_, strict=True))
    X_test = np.random.default_rng(seed).normal(size=(300, d))
    assert_same_ensemble(ours, sk, np.vstack([X, X_test]))


def test_equals_sklearn_adaboost_with_depth_one_trees_where_gini_agrees(make_blobs):
    # Seed chosen so that weighted Gini and weighted error pick the same stump in all 50
    # rounds (true for a few percent of such datasets); asserted below, not assumed.
    X, y, sw = weighted_blobs(make_blobs, 60, 3, 1.0, 10)
    ours = AdaBoostStumps(n_rounds=50).fit(X, y, sample_weight=sw)
    sk = AdaBoostClassifier(estimator=DecisionTreeClassifier(max_depth=1), n_estimators=50,
                            random_state=0).fit(X, y, sample_weight=sw)
    assert len(sk.estimators_) == len(ours.alpha_) == 50
    for m, tree in enumerate(sk.estimators_):
        assert sklearn_stump(tree) == pytest.approx((ours.feature_[m], ours.threshold_[m]))
    X_test = np.random.default_rng(0).normal(size=(300, 3))
    assert_same_ensemble(ours, sk, np.vstack([X, X_test]))


def test_a_perfect_stump_stops_boosting_and_decides_alone():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(60, 3))
    y = np.where(X[:, 1] > 0.2, 1, -1)
    model = AdaBoostStumps().fit(X, y)
    assert model.feature_.tolist() == [1]
    assert model.alpha_[0] > 10.0 and np.isfinite(model.alpha_[0])
    assert_array_equal(model.predict(X), y)


def test_no_informative_feature_gives_an_empty_ensemble_scoring_zero():
    X = np.ones((10, 2))
    y = np.array([1, -1] * 5)
    model = AdaBoostStumps().fit(X, y)
    assert model.alpha_.shape == (0,) and model.feature_.dtype == np.int64
    assert_array_equal(model.decision_function(X), np.zeros(10))
    assert_array_equal(model.predict(X), -np.ones(10))  # 0 is not > 0: background


def test_exported_parameters_follow_the_runtime_stump_convention(make_blobs):
    X, y = make_blobs(100, 5, seed=4)
    params = AdaBoostStumps(n_rounds=10).fit(X, y).export_params()
    assert params["feature"].dtype == np.int64
    assert set(np.unique(params["polarity"])) <= {-1.0, 1.0}
    manual = sum(a * np.where(X[:, f] > t, s, -s) for f, t, s, a in zip(
        params["feature"], params["threshold"], params["polarity"], params["alpha"],
        strict=True))
    assert_allclose(stump_scores(params, X), manual, rtol=1e-12)
