"""model.onnx (SPEC §4): onnxruntime scores like the numpy runtime, for every kind."""

import io
import json
import zipfile

import numpy as np
import onnxruntime
import pytest

from core.bundle import read_test_vectors, write_bundle
from core.config import DetectorConfig, Settings
from core.fitting import fit_detector
from core.onnx_export import INPUT, OUTPUT, detector_to_onnx, onnx_manifest_entry
from core.runtime import Detector, detections
from core.simulation import simulate
from tests.core.test_runtime import KINDS, make_detector, recording

TOLERANCE = 1e-5  # relative to max(1, |score|)


def session(detector: Detector) -> onnxruntime.InferenceSession:
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    return onnxruntime.InferenceSession(
        detector_to_onnx(detector), options, providers=["CPUExecutionProvider"]
    )


def as_input(detector: Detector, X: np.ndarray) -> np.ndarray:
    """Flattened windows (n × C·L, channel by channel) → float32 [n, L, C]."""
    n_channels, length = len(detector.channels), detector.window_length
    return X.reshape(X.shape[0], n_channels, length).transpose(0, 2, 1).astype(np.float32)


def onnx_scores(detector: Detector, X: np.ndarray, sess=None) -> np.ndarray:
    sess = sess or session(detector)
    (scores,) = sess.run([OUTPUT], {INPUT: as_input(detector, X)})
    assert scores.dtype == np.float32 and scores.shape == (X.shape[0],)
    return scores.astype(np.float64)


def assert_close(got: np.ndarray, expected: np.ndarray) -> float:
    """Scores within TOLERANCE·max(1, |expected|); returns the max abs difference."""
    diff = np.abs(got - expected)
    assert np.all(diff <= TOLERANCE * np.maximum(1.0, np.abs(expected))), diff.max()
    return float(diff.max(initial=0.0))


def threshold_between_scores(scores: np.ndarray) -> float:
    """A threshold amid the scores, as far as possible from any of them (crossings exist)."""
    s = np.sort(scores)
    lo, hi = len(s) // 4, 3 * len(s) // 4
    i = lo + int(np.argmax(np.diff(s[lo : hi + 1])))
    return float((s[i] + s[i + 1]) / 2)


def with_threshold(detector: Detector, threshold: float) -> Detector:
    return Detector(
        kind=detector.kind,
        params=detector.params,
        dataset_channels=detector.dataset_channels,
        channel_indices=detector.channel_indices,
        npre=detector.npre,
        npost=detector.npost,
        preprocessing=detector.preprocessing,
        sample_rate_hz=detector.sample_rate_hz,
        threshold=threshold,
    )


def assert_same_detections(detector: Detector, data: np.ndarray) -> None:
    """Scan and model.onnx on every window of a recording fire on the same samples."""
    scanned = detector.scan(data)
    X, anchors = detector.windows(data)
    from_onnx = np.full(data.shape[0], np.nan)
    from_onnx[anchors + detector.npost] = onnx_scores(detector, X)
    np.testing.assert_array_equal(np.isnan(from_onnx), np.isnan(scanned))
    fired = np.nan_to_num(scanned, nan=-np.inf) > detector.threshold
    assert fired.any() and not fired[anchors + detector.npost].all()
    np.testing.assert_array_equal(np.nan_to_num(from_onnx, nan=-np.inf) > detector.threshold, fired)
    for mode in ("first", "continuous"):
        np.testing.assert_array_equal(
            detections(from_onnx, detector.threshold, mode, detector.window_length),
            detector.detect(data, mode),
        )


@pytest.mark.parametrize("offset", ["baseline", "window"])
@pytest.mark.parametrize("kind", KINDS)
def test_random_detectors_score_and_detect_like_the_runtime(kind, offset):
    det = make_detector(kind, offset)
    data = recording(n=600).data
    X, _ = det.windows(data)
    assert_close(onnx_scores(det, X), det.score_windows(X))
    assert_same_detections(with_threshold(det, threshold_between_scores(det.score_windows(X))),
                           data)
    empty = np.empty((0, X.shape[1]))
    assert onnx_scores(det, empty).shape == (0,)


@pytest.fixture(scope="module")
def snap():
    return simulate("snap", parts=4, per_part=3, seed=4)


@pytest.mark.parametrize("offset", ["baseline", "window"])
@pytest.mark.parametrize("kind", KINDS)
def test_trained_detectors_score_and_detect_like_the_runtime(snap, kind, offset):
    params = {"dual_svm": {"length_scale": 60.0}, "rnn": {"max_epochs": 40, "hidden_size": 4}}
    config = DetectorConfig(kind, ("Fz", "Tx"), npre=8, npost=2, params=params.get(kind, {}))
    # as trained before the split (with a test group, boost was left with tied scores)
    settings = Settings(mining_iterations=1, offset=offset, test_fraction=0.0)
    det = fit_detector(snap, "snap", config, settings, seed=0).detector
    sess = session(det)
    for rec in snap.recordings:
        X, _ = det.windows(rec.data)
        assert_close(onnx_scores(det, X, sess), det.score_windows(X))
    data = np.concatenate([r.data for r in snap.recordings[:4]])
    X, _ = det.windows(data)
    assert_same_detections(with_threshold(det, threshold_between_scores(det.score_windows(X))),
                           data)


@pytest.mark.parametrize("kind", KINDS)
def test_the_bundle_holds_a_deterministic_onnx_model_that_reproduces_its_test_vectors(kind):
    det = make_detector(kind, "window", seed=3)
    X, _ = det.windows(recording(seed=2).data)
    first = write_bundle(det, io.BytesIO(), test_windows=X[:40])
    second = write_bundle(det, io.BytesIO(), test_windows=X[:40])
    assert first == second
    with zipfile.ZipFile(io.BytesIO(first)) as zf:
        model = zf.read("model.onnx")
        manifest = json.loads(zf.read("manifest.json"))
        readme = zf.read("README.txt").decode()
    assert model == detector_to_onnx(det)
    assert manifest["onnx"] == onnx_manifest_entry(det)
    assert manifest["onnx"]["input"]["shape"] == ["batch", det.window_length, 2]
    assert manifest["onnx"]["input"]["channels"] == ["Fz", "Fx"]
    assert "onnxruntime" in readme and "model.onnx" in readme
    vectors = read_test_vectors(first)
    sess = onnxruntime.InferenceSession(model, providers=["CPUExecutionProvider"])
    meta = sess.get_modelmeta()
    assert meta.producer_name == "transient" and meta.custom_metadata_map["kind"] == kind
    (scores,) = sess.run([OUTPUT], {INPUT: as_input(det, vectors["windows"])})
    assert vectors["windows"].shape[0] == 40
    assert_close(scores.astype(np.float64), vectors["scores"])


def test_an_unknown_kind_has_no_export():
    det = make_detector("ls", "window")
    det.kind = "forest"
    with pytest.raises(ValueError, match="no ONNX export"):
        detector_to_onnx(det)
