"""The runtime detector and the bundle (SPEC §4): scan ≡ push ≡ training-time scores."""

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

import core.runtime
from core.bundle import BundleError, read_bundle, read_test_vectors, write_bundle
from core.preprocessing import Preprocessing
from core.recordings import Event, Recording
from core.runtime import Detector, detections
from core.training import PreparedRecordings

CHANNELS = ("Fx", "Fy", "Fz", "Tx")
SELECT = (2, 0)
NPRE, NPOST = 6, 3
D = len(SELECT) * (NPRE + 1 + NPOST)


def random_params(kind: str, rng: np.random.Generator) -> dict:
    if kind in ("ls", "primal_svm"):
        return {"coef": rng.normal(size=D), "intercept": np.array(0.3)}
    if kind == "boost":
        return {
            "feature": rng.integers(0, D, size=12).astype(np.int64),
            "threshold": rng.normal(size=12),
            "polarity": rng.choice([-1.0, 1.0], size=12),
            "alpha": rng.uniform(0.1, 1.0, size=12),
        }
    if kind == "dual_svm":
        return {
            "support_vectors": rng.normal(size=(9, D)),
            "dual_coef": rng.normal(size=9),
            "intercept": np.array(-0.1),
            "length_scale": np.array(float(D)),
        }
    h = len(SELECT)
    return {
        "U": rng.normal(size=(h, h)),
        "W": rng.normal(size=(h, h)) * 0.5,
        "b": rng.normal(size=h),
        "V": rng.normal(size=(2, h)),
        "c": rng.normal(size=2),
    }


def make_detector(kind: str, offset: str, seed: int = 0) -> Detector:
    rng = np.random.default_rng(seed)
    return Detector(
        kind=kind,
        params=random_params(kind, rng),
        dataset_channels=CHANNELS,
        channel_indices=SELECT,
        npre=NPRE,
        npost=NPOST,
        preprocessing=Preprocessing(offset, 15, np.array([0.5, 2.0, 1.5, 1.0])),
        sample_rate_hz=250.0,
    )


def recording(seed: int = 1, n: int = 120) -> Recording:
    rng = np.random.default_rng(seed)
    data = rng.normal(size=(n, len(CHANNELS))).cumsum(axis=0) * 0.1 + [3.0, -1.0, 10.0, 0.2]
    return Recording("r", data, CHANNELS, 250.0, "g", (Event("snap", 60),))


KINDS = ("ls", "primal_svm", "boost", "dual_svm", "rnn")


@pytest.mark.parametrize("offset", ["baseline", "window"])
@pytest.mark.parametrize("kind", KINDS)
def test_scan_equals_pushing_samples_one_by_one(kind, offset):
    det = make_detector(kind, offset)
    data = recording().data
    scanned = det.scan(data)
    pushed = np.array([np.nan if (s := det.score_sample(row)) is None else s for row in data])
    np.testing.assert_array_equal(np.isnan(scanned), np.isnan(pushed))
    np.testing.assert_allclose(pushed, scanned, rtol=1e-12, atol=1e-12)
    first = (15 - 1) if offset == "baseline" else NPRE + NPOST
    assert np.isnan(scanned[:first]).all() and not np.isnan(scanned[first:]).any()
    det.reset()  # a new stream starts from scratch
    again = [det.score_sample(row) for row in data[: first + 1]]
    assert again[:-1] == [None] * first and again[-1] == pytest.approx(scanned[first])


@pytest.mark.parametrize("offset", ["baseline", "window"])
@pytest.mark.parametrize("kind", KINDS)
def test_scan_equals_training_time_window_scores(kind, offset):
    det = make_detector(kind, offset)
    rec = recording()
    windows = PreparedRecordings.build([rec], "snap", det.preprocessing).window_set(
        SELECT, NPRE, NPOST, tolerance=0
    )
    scanned = det.scan(rec.data)
    np.testing.assert_allclose(
        scanned[windows.anchor + NPOST], det.score_windows(windows.X), rtol=1e-12, atol=1e-12
    )


def test_detections_first_and_continuous_with_refractory():
    scores = np.array([np.nan, -1, 2, 3, -1, -1, 5, 1, 1, -2, 4])
    assert detections(scores, 0.0, "first", 3).tolist() == [2]
    assert detections(scores, 0.0, "continuous", 3).tolist() == [2, 6, 10]
    assert detections(scores, 0.0, "continuous", 1).tolist() == [2, 3, 6, 7, 8, 10]
    assert detections(scores, 10.0, "first", 3).size == 0


@pytest.mark.parametrize("kind", KINDS)
def test_bundle_round_trip_is_byte_identical_and_reproduces_scores(kind, tmp_path):
    det = make_detector(kind, "baseline")
    rec = recording()
    X, _ = det.windows(rec.data)
    manifest = {"model": {"name": "snap", "version": 1}, "created_at": "2026-12-14T00:00:00Z"}
    first = write_bundle(det, tmp_path / "a.zip", manifest=manifest, test_windows=X[:5])
    second = write_bundle(det, tmp_path / "b.zip", manifest=manifest, test_windows=X[:5])
    assert first == second == (tmp_path / "a.zip").read_bytes()
    loaded, meta = read_bundle(tmp_path / "a.zip")
    assert meta["format"] == "transient-bundle/1" and meta["model"]["version"] == 1
    assert loaded.channels == ("Fz", "Fx") and (loaded.npre, loaded.npost) == (NPRE, NPOST)
    np.testing.assert_array_equal(loaded.scan(rec.data), det.scan(rec.data))
    vectors = read_test_vectors(first)
    np.testing.assert_array_equal(loaded.score_windows(vectors["windows"]), vectors["scores"])
    with zipfile.ZipFile(io.BytesIO(first)) as zf:
        names = zf.namelist()
        assert names == ["manifest.json", "model.npz", "model.onnx", "model.c", "model.h",
                         "test_vectors.npz", "transient_runtime.py", "README.txt"]
        assert "transient_runtime" in zf.read("README.txt").decode()
        # the runtime module itself, byte for byte, not a second implementation
        assert zf.read("transient_runtime.py") == Path(core.runtime.__file__).read_bytes()


def _rezip(payload: bytes, replace: dict) -> bytes:
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(payload)) as src, zipfile.ZipFile(out, "w") as dst:
        for name in src.namelist():
            dst.writestr(name, replace.get(name, src.read(name)))
    return out.getvalue()


def test_bundles_with_pickles_or_bad_manifests_are_refused():
    det = make_detector("ls", "window")
    payload = write_bundle(det, io.BytesIO())
    pickled = io.BytesIO()
    np.savez(pickled, coef=np.array([object()], dtype=object), intercept=np.array(0.0))
    with pytest.raises(BundleError, match="unreadable array archive"):
        read_bundle(_rezip(payload, {"model.npz": pickled.getvalue()}))
    wrong_format = json.dumps({"format": "something/2"}).encode()
    with pytest.raises(BundleError, match="format"):
        read_bundle(_rezip(payload, {"manifest.json": wrong_format}))
    incomplete = json.dumps({"format": "transient-bundle/1", "kind": "ls"}).encode()
    with pytest.raises(BundleError, match="incomplete"):
        read_bundle(_rezip(payload, {"manifest.json": incomplete}))
    with pytest.raises(BundleError, match="not a bundle"):
        read_bundle(b"definitely not a zip")


def test_scan_rejects_a_recording_with_other_columns():
    det = make_detector("ls", "window")
    with pytest.raises(ValueError, match="T×4"):
        det.scan(np.zeros((50, 3)))


def test_load_reads_the_zip_its_bytes_or_the_unzipped_folder(tmp_path):
    import core.runtime as tr

    det = make_detector("rnn", "baseline")
    data = recording().data
    payload = write_bundle(det, tmp_path / "b.zip")
    folder = tmp_path / "unzipped"
    with zipfile.ZipFile(tmp_path / "b.zip") as zf:
        zf.extractall(folder)
    for source in (tmp_path / "b.zip", str(tmp_path / "b.zip"), payload, folder, str(folder)):
        np.testing.assert_array_equal(tr.load(source).scan(data), det.scan(data))
    assert tr.read_test_vectors(folder).keys() == read_test_vectors(payload).keys()
    (folder / "model.npz").unlink()
    with pytest.raises(BundleError, match=r"bundle has no model\.npz"):
        tr.load(folder)


def test_read_csv_gives_columns_by_header_name(tmp_path):
    import core.runtime as tr

    path = tmp_path / "r.csv"
    path.write_text("t,Fz,Fx\n0.0,1.5,2\n0.004,-1e-3,3\n\n")
    columns = tr.read_csv(path)
    assert list(columns) == ["t", "Fz", "Fx"]
    np.testing.assert_array_equal(columns["Fz"], [1.5, -1e-3])
    path.write_text("Fz,Fx\n1,oops\n")
    with pytest.raises(ValueError, match="not a numeric CSV"):
        tr.read_csv(path)
    path.write_text("")
    with pytest.raises(ValueError, match="header row"):
        tr.read_csv(path)
