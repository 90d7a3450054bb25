"""Training with hard-negative mining and seeds (S III-C), and the costs J, J1, J2.

The functions here are what every later stage (the staged search, the RNN search, the
final selection) calls to train and score one configuration.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from sklearn.base import BaseEstimator, clone

from .preprocessing import Preprocessing
from .recordings import Dataset, Recording
from .windows import IGNORED, POSITIVE, WindowSet, anchor_labels


def window_cost(fp: int, fn: int, cost_fp: float, cost_fn: float) -> float:
    """J = cost_fp·n_fp + cost_fn·n_fn (S eq. 1)."""
    return float(cost_fp * fp + cost_fn * fn)


def j1(cost: float, npost: int, p1: float) -> float:
    """J1 = J + p1·npost², the npost sweep's measure (S eq. 10)."""
    return float(cost + p1 * npost * npost)


def j2(cost: float, npre: int, p2: float) -> float:
    """J2 = J + p2·npre, the npre sweep's measure (S III-F-3)."""
    return float(cost + p2 * npre)


def split_groups(
    groups: Sequence[str], validation_fraction: float, test_fraction: float, seed: int
) -> tuple[list[str], list[str], list[str]]:
    """Training, validation and test groups, no group in two of them (S III-A, SPEC §3).

    The groups are shuffled by ``seed``. The test part takes ``round(test_fraction·n)``
    groups — at least one, and at most all but two — when there are at least 4 groups
    and ``test_fraction`` > 0; otherwise none. Validation takes
    ``round(validation_fraction·m)`` of the ``m`` other groups (at least one, at most all
    but one) and training the rest. Validation is drawn first, so that without a test set
    the split is what it was before there was one.
    """
    groups = list(groups)
    n = len(groups)
    if n < 2:
        raise ValueError(f"a split by group needs ≥ 2 groups, the dataset has {n}")
    n_test = min(max(round(test_fraction * n), 1), n - 2) if n >= 4 and test_fraction > 0 else 0
    rest = n - n_test
    n_val = min(max(round(validation_fraction * rest), 1), rest - 1)
    order = [groups[i] for i in np.random.default_rng(seed).permutation(n)]
    validation, test = order[:n_val], order[n_val:n_val + n_test]
    train = [g for g in groups if g not in set(validation) | set(test)]
    return train, sorted(validation), sorted(test)


def split_by_group(
    dataset: Dataset, validation_fraction: float, seed: int
) -> tuple[Dataset, Dataset]:
    """Training and validation sets with no group in both (S III-A), without a test set:
    the groups as :func:`split_groups` chooses them with ``test_fraction`` 0."""
    train, validation, _ = split_groups(dataset.groups, validation_fraction, 0.0, seed)
    return tuple(dataset.select(r.name for r in dataset.recordings if r.group in set(part))
                 for part in (train, validation))


@dataclass(frozen=True, eq=False)
class PreparedRecordings:
    """Preprocessed signals of some recordings with the event indices of one label."""

    names: tuple[str, ...]
    signals: tuple[np.ndarray, ...]
    events: tuple[np.ndarray, ...]
    preprocessing: Preprocessing

    @classmethod
    def build(
        cls, recordings: Sequence[Recording], label: str, preprocessing: Preprocessing
    ) -> PreparedRecordings:
        return cls(
            tuple(r.name for r in recordings),
            tuple(preprocessing.prepare(r.data) for r in recordings),
            tuple(r.event_indices(label) for r in recordings),
            preprocessing,
        )

    def window_set(
        self, channels: Sequence[int], npre: int, npost: int, tolerance: int
    ) -> WindowSet:
        """All labelled windows (ignored anchors dropped) of these recordings."""
        parts = []
        for k, (signal, events) in enumerate(zip(self.signals, self.events, strict=True)):
            X, anchors = self.preprocessing.windows(signal, channels, npre, npost)
            labels = anchor_labels(anchors, events, tolerance)
            keep = labels != IGNORED
            parts.append(
                WindowSet(X[keep], labels[keep], np.full(keep.sum(), k, np.int64), anchors[keep])
            )
        return WindowSet.concatenate(parts, len(channels) * (npre + 1 + npost))


@dataclass(frozen=True)
class MiningTrace:
    """What hard-negative mining did: trainings run and windows finally trained on."""

    trainings: int
    n_selected: int


def initial_selection(
    windows: WindowSet, background_per_recording: int, rng: np.random.Generator
) -> np.ndarray:
    """Mask of all positive windows plus N random background windows per recording (S III-C)."""
    selected = windows.y == POSITIVE
    background = np.flatnonzero(windows.y != POSITIVE)
    for k in np.unique(windows.recording[background]):
        candidates = background[windows.recording[background] == k]
        take = min(background_per_recording, candidates.size)
        selected[rng.choice(candidates, size=take, replace=False)] = True
    return selected


def train_with_mining(
    estimator: BaseEstimator,
    windows: WindowSet,
    *,
    seed: int,
    background_per_recording: int = 20,
    mining_iterations: int = 10,
    decision_threshold: float = 0.0,
) -> tuple[BaseEstimator, MiningTrace]:
    """Train with hard-negative mining (S III-C).

    Start from the positives and ``background_per_recording`` random background windows per
    recording (chosen by ``seed``); train; classify *all* background windows; add those
    misclassified that are not yet selected; retrain; stop when none are new or after
    ``mining_iterations`` trainings.
    """
    if not (windows.y == POSITIVE).any() or (windows.y == POSITIVE).all():
        raise ValueError("training windows need both positives and background")
    rng = np.random.default_rng(seed)
    selected = initial_selection(windows, background_per_recording, rng)
    background = np.flatnonzero(windows.y != POSITIVE)
    for trainings in range(1, mining_iterations + 1):
        model = clone(estimator).fit(windows.X[selected], windows.y[selected])
        scores = model.decision_function(windows.X[background])
        fooled = background[scores > decision_threshold]
        new = fooled[~selected[fooled]]
        if new.size == 0 or trainings == mining_iterations:
            break
        selected[new] = True
    return model, MiningTrace(trainings, int(selected.sum()))


def count_errors(
    y: np.ndarray, scores: np.ndarray, decision_threshold: float = 0.0
) -> tuple[int, int, int, int]:
    """(tp, fp, fn, tn) of scores thresholded at ``decision_threshold`` against y ∈ {−1, +1}."""
    predicted = scores > decision_threshold
    positive = y == POSITIVE
    tp = int(np.count_nonzero(predicted & positive))
    fp = int(np.count_nonzero(predicted & ~positive))
    fn = int(np.count_nonzero(~predicted & positive))
    tn = int(np.count_nonzero(~predicted & ~positive))
    return tp, fp, fn, tn


def seed_costs(
    estimator: BaseEstimator,
    train: WindowSet,
    validation: WindowSet,
    seeds: Sequence[int],
    *,
    cost_fp: float,
    cost_fn: float,
    background_per_recording: int = 20,
    mining_iterations: int = 10,
    decision_threshold: float = 0.0,
) -> list[float]:
    """Validation cost J (eq. 1) of one configuration trained once per seed (S III-C).

    The configuration's score is the mean of the returned costs.
    """
    costs = []
    for seed in seeds:
        model, _ = train_with_mining(
            estimator,
            train,
            seed=int(seed),
            background_per_recording=background_per_recording,
            mining_iterations=mining_iterations,
            decision_threshold=decision_threshold,
        )
        _, fp, fn, _ = count_errors(
            validation.y, model.decision_function(validation.X), decision_threshold
        )
        costs.append(window_cost(fp, fn, cost_fp, cost_fn))
    return costs
