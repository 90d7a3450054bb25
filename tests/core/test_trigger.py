"""The trigger of SPEC §3/§4: push, detect and the stream replay count the same detections
(threshold, arming, refractory period, mode ``first`` latching until reset), and a
recording or sample holding only the detector's channels is enough."""

import pickle

import numpy as np
import pytest

from core.bundle import read_bundle, write_bundle
from core.config import Settings
from core.evaluation import stream_replay
from core.recordings import Event, Recording
from core.runtime import Detector, Trigger, detections
from tests.core.test_onnx import threshold_between_scores
from tests.core.test_runtime import CHANNELS, KINDS, make_detector, recording


def retriggered(det: Detector, threshold: float, mode: str, refractory: int | None = None,
                arming_s: float = 0.0) -> Detector:
    return Detector(kind=det.kind, params=det.params, dataset_channels=det.dataset_channels,
                    channel_indices=det.channel_indices, npre=det.npre, npost=det.npost,
                    preprocessing=det.preprocessing, sample_rate_hz=det.sample_rate_hz,
                    threshold=threshold, mode=mode, refractory=refractory, arming_s=arming_s)


def pushed(det: Detector, rows) -> list[int]:
    return [n for n, row in enumerate(rows) if det.push(row)]


def test_detections_honour_arming_refractory_and_mode():
    scores = np.array([np.nan, -1, 2, 3, -1, -1, 5, 1, 1, -2, 4])
    assert detections(scores, 0.0, "continuous", 3, arming=3).tolist() == [3, 6, 10]
    assert detections(scores, 0.0, "first", 3, arming=3).tolist() == [3]
    assert detections(scores, 0.0, "first", 3, arming=11).size == 0
    assert detections(scores, 0.0, "continuous", 3, arming=0).tolist() == [2, 6, 10]
    with pytest.raises(ValueError, match="unknown replay mode"):
        detections(scores, 0.0, "sometimes", 3)
    with pytest.raises(ValueError, match="refractory"):
        Trigger("first", 0)


@pytest.mark.parametrize("mode", ["first", "continuous"])
@pytest.mark.parametrize("offset", ["baseline", "window"])
@pytest.mark.parametrize("kind", KINDS)
def test_push_fires_exactly_where_detect_and_the_replay_do(kind, offset, mode):
    base = make_detector(kind, offset)
    data = recording(n=400).data
    X, _ = base.windows(data)
    threshold = threshold_between_scores(base.score_windows(X))
    det = retriggered(base, threshold, mode, refractory=7, arming_s=0.1)  # 25 samples
    fired = det.detect(data)
    assert fired.size and (fired >= 25).all()
    if mode == "first":
        assert fired.size == 1
    else:
        assert fired.size > 1 and (np.diff(fired) >= 7).all()
    assert pushed(det, data) == fired.tolist()
    if mode == "first":
        assert pushed(det, data) == []  # latched: nothing more until reset()
    det.reset()
    assert pushed(det, data) == fired.tolist()
    rec = Recording("r", data, CHANNELS, 250.0, "g", (Event("snap", 60),))
    [replayed] = stream_replay(det, [rec], "snap", tolerance=2, max_delay=5)
    assert replayed.detections == fired.tolist()


def test_arming_holds_back_detections_that_would_count_otherwise():
    base = make_detector("ls", "window")
    data = recording(n=400).data
    X, _ = base.windows(data)
    threshold = threshold_between_scores(base.score_windows(X))
    unarmed = retriggered(base, threshold, "continuous", refractory=1).detect(data)
    arming = int(unarmed[len(unarmed) // 2])
    armed = retriggered(base, threshold, "continuous", refractory=1,
                        arming_s=arming / 250.0)
    assert armed.arming == arming
    assert armed.detect(data).tolist() == [s for s in unarmed.tolist() if s >= arming]
    assert pushed(armed, data) == armed.detect(data).tolist()


def test_a_pickled_detector_keeps_its_latch():
    base = make_detector("boost", "baseline")
    data = recording(n=400).data
    X, _ = base.windows(data)
    det = retriggered(base, threshold_between_scores(base.score_windows(X)), "first")
    (first,) = det.detect(data)
    assert pushed(det, data[: first + 1]) == [first]
    clone = pickle.loads(pickle.dumps(det))
    assert pushed(clone, data[first + 1 :]) == []
    clone.reset()
    assert pushed(clone, data) == [first]


@pytest.mark.parametrize("offset", ["baseline", "window"])
@pytest.mark.parametrize("kind", KINDS)
def test_the_detectors_channels_alone_by_name_or_in_order_are_enough(kind, offset):
    det = make_detector(kind, offset)  # reads Fz, Fx of Fx, Fy, Fz, Tx
    data = recording(n=200).data
    full = det.scan(data)
    own = data[:, [2, 0]]
    by_name = {"Tx": data[:, 3], "Fx": data[:, 0], "Fz": data[:, 2], "extra": data[:, 1]}
    np.testing.assert_array_equal(det.scan(own), full)
    np.testing.assert_array_equal(det.scan(by_name), full)
    structured = np.rec.fromarrays([data[:, 0], data[:, 2]], names="Fx,Fz")
    np.testing.assert_array_equal(det.scan(structured), full)
    det.reset()
    in_order = [det.score_sample(row) for row in own]
    det.reset()
    named = [det.score_sample({"Fx": row[0], "Fz": row[2], "time": 0.0}) for row in data]
    det.reset()
    as_text = [det.score_sample({"Fz": str(row[2]), "Fx": str(row[0])}) for row in data]
    for streamed in (in_order, named, as_text):
        got = np.array([np.nan if s is None else s for s in streamed])
        np.testing.assert_allclose(got, full, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match=r"missing the detector's channels \['Fx'\]"):
        det.scan({"Fz": data[:, 2]})
    with pytest.raises(ValueError, match="detector's 2 channels"):
        det.score_sample([1.0, 2.0, 3.0])


def test_the_manifest_documents_the_trigger_and_the_bundle_restores_it(tmp_path):
    det = retriggered(make_detector("ls", "baseline"), 0.25, "continuous", refractory=9,
                      arming_s=0.1)
    loaded, manifest = read_bundle(write_bundle(det, tmp_path / "b.zip"))
    trigger = manifest["trigger"]
    assert {k: trigger[k] for k in ("threshold", "mode", "refractory", "arming_s",
                                    "arming_samples")} == {
        "threshold": 0.25, "mode": "continuous", "refractory": 9, "arming_s": 0.1,
        "arming_samples": 25}
    assert "refractory" in trigger["rule"] and "reset()" in trigger["rule"]
    assert (loaded.mode, loaded.refractory, loaded.arming, loaded.threshold) == (
        "continuous", 9, 25, 0.25)
    default = make_detector("ls", "window")
    assert (default.mode, default.refractory, default.arming) == ("first", 10, 0)


def test_arming_is_a_checked_job_setting():
    assert Settings().arming_s == 0.0
    assert Settings(arming_s=0.1).arming_s == 0.1
    for bad in (-0.1, 61.0):
        with pytest.raises(ValueError, match="arming_s"):
            Settings(arming_s=bad)
    with pytest.raises(ValueError, match="arming_s must be a number"):
        Settings.from_dict({"arming_s": "soon"})
