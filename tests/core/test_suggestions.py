"""Suggested events (change points of the standardised derivative) and viewer samples."""

from __future__ import annotations

import numpy as np
import pytest

from core.downsample import view_samples
from core.simulation import simulate
from core.suggestions import suggest_events


@pytest.mark.parametrize("motion", ["snap", "slide"])
def test_the_best_suggestion_lies_at_the_simulated_event(motion):
    dataset = simulate(motion, parts=6, per_part=2, seed=4)
    offsets = [suggest_events(r.data)[0].index - r.events[0].index for r in dataset]
    within = np.mean(np.abs(offsets) <= 2)
    assert within >= 0.9, offsets


def test_a_sudden_drop_is_found_at_its_first_moved_sample():
    rng = np.random.default_rng(0)
    t = np.arange(500)
    # a loading ramp that gives way within two samples (a snap), and a noisy channel
    ramp = 0.02 * t - np.clip(t - 299, 0, 2) * 1.5 + rng.normal(0, 0.01, 500)
    data = np.stack([ramp, rng.normal(0, 1.0, 500)], axis=1)
    found = suggest_events(data, limit=3)
    assert abs(found[0].index - 300) <= 1
    assert [s.rank for s in found] == [1, 2, 3]
    assert found[0].strength > found[1].strength


def test_suggestions_are_separated_and_skip_labelled_events():
    rng = np.random.default_rng(1)
    data = rng.normal(0, 0.01, (2000, 3))
    for at in (400, 1200):
        data[at:, 0] += 5.0  # two jumps
    found = suggest_events(data, limit=2, min_separation=100)
    assert sorted(abs(s.index - a) <= 1 for s, a in zip(sorted(found, key=lambda s: s.index),
                                                      (400, 1200), strict=True)) == [True] * 2
    again = suggest_events(data, limit=1, min_separation=100,
                           exclude=tuple(s.index for s in found if abs(s.index - 400) <= 1))
    assert abs(again[0].index - 1200) <= 1


def test_constant_channels_and_short_recordings_are_harmless():
    data = np.zeros((100, 2))
    data[60:, 1] = 1.0
    assert abs(suggest_events(data)[0].index - 60) <= 1
    assert suggest_events(np.zeros((2, 3))) == []
    with pytest.raises(ValueError, match="limit"):
        suggest_events(data, limit=0)


def test_view_samples_keep_every_extreme_of_a_long_range():
    rng = np.random.default_rng(2)
    data = rng.normal(size=(100_003, 2))
    data[54_321, 1] = 50.0
    view = view_samples(data, 0, data.shape[0], 1000)
    assert view.mode == "minmax" and view.x.size == 1000 == view.values.shape[1]
    assert np.all(np.diff(view.x) > 0)
    assert view.values[1].max() == 50.0
    assert view.values[0].min() == data[:, 0].min()
    zoom = view_samples(data, 54_300, 54_400, 1000, columns=[1])
    assert zoom.mode == "full" and zoom.x.tolist() == list(range(54_300, 54_400))
    np.testing.assert_array_equal(zoom.values[0], data[54_300:54_400, 1])
    with pytest.raises(ValueError):
        view_samples(data, 10, 5, 100)
