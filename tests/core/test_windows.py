"""Windows, labels and preprocessing (SPEC §3) against straightforward loops."""

import numpy as np
import pytest

from core.preprocessing import Preprocessing, fit_preprocessing
from core.windows import (
    BACKGROUND,
    IGNORED,
    POSITIVE,
    anchor_labels,
    anchor_range,
    flatten,
    window_view,
)


def naive_windows(signal, channels, npre, npost, anchors):
    return np.array(
        [np.concatenate([signal[a - npre : a + npost + 1, c] for c in channels]) for a in anchors]
    )


@pytest.mark.parametrize(("npre", "npost"), [(0, 0), (3, 0), (0, 4), (5, 2)])
def test_windows_are_flattened_channel_by_channel(npre, npost):
    rng = np.random.default_rng(0)
    signal = rng.normal(size=(40, 4))
    X = flatten(window_view(signal[:, [2, 0]], npre, npost))
    anchors = np.arange(npre, 40 - npost)
    np.testing.assert_array_equal(X, naive_windows(signal, [2, 0], npre, npost, anchors))


def test_anchor_range_respects_the_causal_baseline():
    assert anchor_range(100, 5, 3) == (5, 97)
    # a window may only end once 25 baseline samples are known: anchor + npost ≥ 24
    assert anchor_range(100, 5, 3, first_end=24) == (21, 97)
    assert anchor_range(5, 5, 3) == (5, 5)  # nothing fits


def test_labels_positive_ignored_background():
    anchors = np.arange(0, 30)
    labels = anchor_labels(anchors, np.array([10, 20]), tolerance=2)
    assert labels[10] == POSITIVE and labels[20] == POSITIVE
    assert set(np.flatnonzero(labels == IGNORED)) == {8, 9, 11, 12, 18, 19, 21, 22}
    assert (labels[[0, 7, 13, 17, 23, 29]] == BACKGROUND).all()
    exact = anchor_labels(anchors, np.array([10]), tolerance=0)
    assert (exact == IGNORED).sum() == 0 and (exact == POSITIVE).sum() == 1
    assert (anchor_labels(anchors, np.array([], dtype=np.int64), 2) == BACKGROUND).all()


def test_baseline_offset_is_causal_and_scaled():
    rng = np.random.default_rng(1)
    data = rng.normal(size=(60, 3)) + np.array([5.0, -2.0, 0.5])
    prep = Preprocessing("baseline", 10, np.array([2.0, 1.0, 0.5]))
    prepared = prep.prepare(data)
    expected = (data - data[:10].mean(axis=0)) * [2.0, 1.0, 0.5]
    np.testing.assert_allclose(prepared, expected, rtol=0, atol=1e-12)
    X, anchors = prep.windows(prepared, [0, 2], npre=4, npost=2)
    assert anchors[0] + 2 == 9  # first window ends on the last baseline sample
    np.testing.assert_allclose(X, naive_windows(prepared, [0, 2], 4, 2, anchors))


def test_window_offset_removes_each_windows_mean():
    rng = np.random.default_rng(2)
    data = rng.normal(size=(50, 2)) + 100.0
    prep = Preprocessing("window", 10, np.ones(2))
    X, anchors = prep.windows(prep.prepare(data), [0, 1], npre=3, npost=3)
    per_channel = X.reshape(len(anchors), 2, 7)
    np.testing.assert_allclose(per_channel.mean(axis=2), 0.0, atol=1e-12)
    raw = naive_windows(data, [0, 1], 3, 3, anchors).reshape(len(anchors), 2, 7)
    np.testing.assert_allclose(per_channel, raw - raw.mean(axis=2, keepdims=True), atol=1e-12)


def test_prescaling_equalises_channel_magnitudes_on_training_data():
    rng = np.random.default_rng(3)
    recordings = [rng.normal(size=(200, 3)) * [100.0, 1.0, 0.01] + [7.0, 0, 3] for _ in range(4)]
    prep = fit_preprocessing(recordings, "baseline", 20)
    scaled = np.concatenate([prep.prepare(r) for r in recordings])
    assert np.allclose(scaled.std(axis=0), 1.0, rtol=0.1)
    constant = fit_preprocessing([np.ones((30, 2))], "window", 5)
    assert np.array_equal(constant.scale, [1.0, 1.0])


def test_preprocessing_round_trips_through_json():
    prep = Preprocessing("window", 12, np.array([0.5, 3.0]))
    again = Preprocessing.from_dict(prep.to_dict())
    assert again.offset == "window" and again.baseline_samples == 12
    np.testing.assert_array_equal(again.scale, prep.scale)
    with pytest.raises(ValueError, match="offset"):
        Preprocessing("median", 3, np.ones(1))
