"""Streaming edge cases of Detector.score_sample and push (fast per-kind scorers) and
measure_latency (SPEC §4).

No timed assertions: only the structure of the latency record and that measuring leaves
the detector as a fresh stream.
"""

import copy
import pickle

import numpy as np
import pytest

from core.preprocessing import Preprocessing
from core.runtime import Detector, measure_latency, push_times
from tests.core.test_runtime import CHANNELS, KINDS, make_detector, recording


def pushed_scores(det: Detector, data: np.ndarray) -> np.ndarray:
    return np.array([np.nan if (s := det.score_sample(row)) is None else s for row in data])


def assert_streams_as_it_scans(det: Detector, data: np.ndarray) -> None:
    scanned = det.scan(data)
    det.reset()
    pushed = pushed_scores(det, data)
    np.testing.assert_array_equal(np.isnan(scanned), np.isnan(pushed))
    np.testing.assert_allclose(pushed, scanned, rtol=1e-12, atol=1e-12)


def detector(kind: str, offset: str, npre: int, npost: int, select, baseline: int, seed=0):
    rng = np.random.default_rng(seed)
    d = len(select) * (npre + 1 + npost)
    if kind in ("ls", "primal_svm"):
        params = {"coef": rng.normal(size=d), "intercept": np.array(0.3)}
    elif kind == "boost":
        params = {"feature": rng.integers(0, d, size=30).astype(np.int64),
                  "threshold": rng.normal(size=30) * 0.5, "polarity": rng.choice([-1.0, 1.0], 30),
                  "alpha": rng.uniform(0.1, 1.0, size=30)}
    elif kind == "dual_svm":
        params = {"support_vectors": rng.normal(size=(40, d)), "dual_coef": rng.normal(size=40),
                  "intercept": np.array(-0.1), "length_scale": np.array(float(d))}
    else:
        h = len(select) + 1  # a hidden size other than the channel count
        params = {"U": rng.normal(size=(h, len(select))), "W": rng.normal(size=(h, h)) * 0.5,
                  "b": rng.normal(size=h), "V": rng.normal(size=(2, h)), "c": rng.normal(size=2)}
    return Detector(kind=kind, params=params, dataset_channels=CHANNELS, channel_indices=select,
                    npre=npre, npost=npost,
                    preprocessing=Preprocessing(offset, baseline, np.array([0.5, 2.0, 1.5, 1.0])),
                    sample_rate_hz=250.0)


@pytest.mark.parametrize("offset", ["baseline", "window"])
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize(("npre", "npost", "select", "baseline"), [
    (0, 0, (1,), 1),          # one-sample windows, baseline known at once
    (3, 2, (3, 1, 0), 40),    # baseline far longer than the window
    (12, 5, (2,), 5),         # window longer than the baseline
])
def test_push_equals_scan_for_other_geometries(kind, offset, npre, npost, select, baseline):
    det = detector(kind, offset, npre, npost, select, baseline)
    data = recording(seed=3, n=150).data
    assert_streams_as_it_scans(det, data)
    assert type(det._stream).__name__ != "_Generic"  # the fast scorer, not the fallback
    assert_streams_as_it_scans(det, data)  # and again after a reset


@pytest.mark.parametrize("offset", ["baseline", "window"])
@pytest.mark.parametrize("kind", KINDS)
def test_a_pickled_or_copied_detector_continues_the_stream(kind, offset):
    det = make_detector(kind, offset)
    data = recording().data
    scanned = det.scan(data)
    det.reset()
    for row in data[:40]:
        det.score_sample(row)
    for clone in (pickle.loads(pickle.dumps(det)), copy.deepcopy(det)):
        rest = pushed_scores(clone, data[40:])
        np.testing.assert_allclose(rest, scanned[40:], rtol=1e-12, atol=1e-12)
    fresh = pickle.loads(pickle.dumps(make_detector(kind, offset)))
    np.testing.assert_allclose(pushed_scores(fresh, data), scanned, rtol=1e-12, atol=1e-12)


def test_push_accepts_lists_and_other_dtypes_and_rejects_a_wrong_width():
    det = make_detector("ls", "baseline")
    data = recording().data
    scanned = det.scan(data)
    det.reset()
    pushed = [det.score_sample(list(row)) for row in data]
    assert pushed[-1] == pytest.approx(scanned[-1], rel=1e-12)
    det.reset()
    pushed = [det.score_sample(row.astype(np.float32)) for row in data]
    assert pushed[-1] == pytest.approx(det.scan(data.astype(np.float32))[-1], rel=1e-12)
    with pytest.raises(ValueError, match="expected a sample of 4 values"):
        det.score_sample(np.zeros(3))
    with pytest.raises(ValueError, match="expected a sample of 4 values"):
        det.score_sample(np.zeros(5))


def test_parameters_the_fast_scorer_cannot_take_fall_back_to_the_generic_one():
    det = make_detector("ls", "window")
    det.params["coef"] = det.params["coef"][:-1]  # does not match the window
    with pytest.raises(ValueError):
        det.scan(recording().data)
    with pytest.raises(ValueError):  # push fails the same way, on its first window
        for row in recording().data:
            det.score_sample(row)
    unknown = make_detector("ls", "window")
    unknown.kind = "mystery"
    with pytest.raises(ValueError, match="unknown classifier kind"):
        for row in recording().data:
            unknown.score_sample(row)


@pytest.mark.parametrize("kind", KINDS)
def test_measure_latency_reports_percentiles_and_leaves_a_fresh_stream(kind):
    det = make_detector(kind, "baseline")
    data = recording().data
    half = [det.score_sample(row) for row in data[:50]]  # a stream in progress …
    assert half[-1] is not None
    latency = measure_latency(det, n=300)
    assert set(latency) == {"push_p50_us", "push_p99_us", "samples", "machine"}
    assert latency["samples"] == 300
    assert 0 < latency["push_p50_us"] <= latency["push_p99_us"]
    assert isinstance(latency["machine"], str) and "cores" in latency["machine"]
    # … is forgotten: the next push is a recording's first sample, and push ≡ scan
    np.testing.assert_allclose(pushed_scores(det, data), det.scan(data), rtol=1e-12,
                               atol=1e-12)


def test_measure_latency_cycles_through_given_samples():
    det = make_detector("rnn", "window")
    data = recording().data[:40]  # shorter than warm-up + n: cycled
    times = push_times(det, data, n=100)
    assert times.shape == (100,) and times.dtype == np.int64 and (times > 0).all()
    latency = measure_latency(det, data, n=100)
    assert latency["samples"] == 100
    assert det.score_sample(data[0]) is None  # reset afterwards
    with pytest.raises(ValueError, match="T×4"):
        measure_latency(det, data[:, :3])  # 2 columns are the model's own: accepted
    with pytest.raises(ValueError, match="n must be"):
        measure_latency(det, n=0)

