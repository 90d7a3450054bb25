"""model.c + model.h (SPEC §4): compiled with cc, the C detector scores the bundle's test
vectors as numpy does (float64, 1e-5 relative) and triggers on the same samples as the
Python runtime on whole recordings, for every kind, both offset modes and both replay
modes."""

from __future__ import annotations

import io
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from core.bundle import read_test_vectors, write_bundle
from core.c_export import c_source
from core.config import DetectorConfig, Settings
from core.fitting import fit_detector
from core.runtime import Detector
from core.simulation import simulate
from tests.core.test_onnx import threshold_between_scores
from tests.core.test_runtime import KINDS, make_detector, recording
from tests.core.test_trigger import retriggered

CC = shutil.which("cc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")

HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "model.h"

/* harness windows N: N preprocessed windows on stdin (doubles) -> one score per line.
 * harness stream T1 T2 ...: recordings of T_i raw samples on stdin, reset between them
 * -> per sample "score fired". */
int main(int argc, char **argv)
{
    static double w[TRANSIENT_FEATURES];
    static transient_detector d;
    double s[TRANSIENT_CHANNELS];
    long i, n;
    int r;
    if (argc < 3)
        return 2;
    if (strcmp(argv[1], "windows") == 0) {
        n = atol(argv[2]);
        for (i = 0; i < n; ++i) {
            if (fread(w, sizeof(double), TRANSIENT_FEATURES, stdin) != TRANSIENT_FEATURES)
                return 3;
            printf("%.17g\n", transient_score_window(w));
        }
        return 0;
    }
    transient_init(&d);
    for (r = 2; r < argc; ++r) {
        n = atol(argv[r]);
        transient_reset(&d);
        for (i = 0; i < n; ++i) {
            int fired;
            if (fread(s, sizeof(double), TRANSIENT_CHANNELS, stdin) != TRANSIENT_CHANNELS)
                return 3;
            fired = transient_push(&d, s);
            printf("%.17g %d\n", transient_last_score(&d), fired);
        }
    }
    return 0;
}
"""


def compile_bundle(bundle: bytes, folder: Path) -> Path:
    """Extract model.c + model.h and build them with the test harness; no warnings."""
    folder.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(io.BytesIO(bundle)) as zf:
        for name in ("model.c", "model.h"):
            (folder / name).write_bytes(zf.read(name))
    (folder / "harness.c").write_text(HARNESS)
    program = folder / "harness"
    done = subprocess.run([CC, "-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-o",
                           str(program), "harness.c", "model.c", "-lm"], cwd=folder,
                          capture_output=True, text=True)
    assert done.returncode == 0 and not done.stderr, done.stderr
    return program


def c_window_scores(program: Path, windows: np.ndarray) -> np.ndarray:
    done = subprocess.run([str(program), "windows", str(len(windows))], check=True,
                          input=np.ascontiguousarray(windows, dtype=np.float64).tobytes(),
                          capture_output=True)
    return np.array([float(x) for x in done.stdout.split()], dtype=np.float64)


def c_stream(program: Path, recordings: list[np.ndarray]) -> list[tuple[np.ndarray, list]]:
    """Per recording: the C scores of every sample and the samples where push returned 1."""
    payload = b"".join(np.ascontiguousarray(r, dtype=np.float64).tobytes() for r in recordings)
    done = subprocess.run([str(program), "stream", *(str(len(r)) for r in recordings)],
                          input=payload, check=True, capture_output=True)
    rows = [line.split() for line in done.stdout.decode().splitlines()]
    out, start = [], 0
    for r in recordings:
        part = rows[start : start + len(r)]
        start += len(r)
        scores = np.array([float(s) for s, _ in part])
        out.append((scores, [n for n, (_, fired) in enumerate(part) if fired == "1"]))
    return out


def assert_c_matches(det: Detector, bundle: bytes, recordings: list[np.ndarray],
                     folder: Path) -> int:
    """Test vectors within 1e-5 relative; scores and triggers on whole recordings equal
    the Python runtime's. Returns how many detections were compared."""
    program = compile_bundle(bundle, folder)
    vectors = read_test_vectors(bundle)
    assert len(vectors["windows"]) > 0
    np.testing.assert_allclose(c_window_scores(program, vectors["windows"]), vectors["scores"],
                               rtol=1e-5, atol=1e-9)
    own = [r[:, list(det.channel_indices)] for r in recordings]  # the model's channels only
    compared = 0
    for data, (scores, fired) in zip(recordings, c_stream(program, own), strict=True):
        np.testing.assert_allclose(scores, det.scan(data), rtol=1e-9, atol=1e-9)
        assert fired == det.detect(data).tolist()
        det.reset()
        assert fired == [n for n, row in enumerate(data) if det.push(row)]
        compared += len(fired)
    return compared


@pytest.mark.parametrize("mode", ["first", "continuous"])
@pytest.mark.parametrize("offset", ["baseline", "window"])
@pytest.mark.parametrize("kind", KINDS)
def test_random_detectors_in_c_score_and_trigger_like_the_runtime(kind, offset, mode, tmp_path):
    base = make_detector(kind, offset)
    recordings = [recording(seed=s, n=400).data for s in (1, 2, 3)]
    X, _ = base.windows(recordings[0])
    det = retriggered(base, threshold_between_scores(base.score_windows(X)), mode,
                      refractory=7, arming_s=0.1)
    bundle = write_bundle(det, io.BytesIO(), test_windows=X[:50])
    compared = assert_c_matches(det, bundle, recordings, tmp_path)
    assert compared >= (1 if mode == "first" else 2)


@pytest.fixture(scope="module")
def snap():
    return simulate("snap", parts=4, per_part=3, seed=4)


@pytest.mark.parametrize("offset", ["baseline", "window"])
@pytest.mark.parametrize("kind", KINDS)
def test_trained_detectors_in_c_score_and_trigger_like_the_runtime(snap, kind, offset,
                                                                   tmp_path):
    params = {"dual_svm": {"length_scale": 200.0, "P": 100.0},
              "rnn": {"max_epochs": 40, "hidden_size": 4}}
    config = DetectorConfig(kind, ("Fz", "Tx"), npre=8, npost=2, params=params.get(kind, {}))
    settings = Settings(mining_iterations=2, offset=offset, arming_s=0.02)
    det = fit_detector(snap, "snap", config, settings, seed=0).detector
    recordings = [r.data for r in snap.recordings]
    X = np.concatenate([det.windows(r)[0] for r in recordings[:2]])
    bundle = write_bundle(det, io.BytesIO(), test_windows=X[::5])
    assert assert_c_matches(det, bundle, recordings, tmp_path) >= 1


def test_non_finite_parameters_and_unknown_kinds_have_no_c_export():
    det = make_detector("ls", "window")
    det.params["coef"] = det.params["coef"].copy()
    det.params["coef"][0] = np.inf
    with pytest.raises(ValueError, match="not finite"):
        c_source(det)
    det.kind = "forest"
    with pytest.raises(ValueError, match="no C export"):
        c_source(det)


def test_channel_names_that_look_like_c_are_quoted_and_compile(tmp_path):
    base = make_detector("ls", "window")
    det = Detector(kind="ls", params=base.params, dataset_channels=('F"x', "Fy", "F*/z", "T\\x"),
                   channel_indices=base.channel_indices, npre=base.npre, npost=base.npost,
                   preprocessing=base.preprocessing, sample_rate_hz=250.0)
    X, _ = det.windows(recording().data)
    bundle = write_bundle(det, io.BytesIO(), test_windows=X[:5])
    assert assert_c_matches(det, bundle, [recording(n=200).data], tmp_path) >= 0
    assert '"F*/z", "F\\"x"' in c_source(det)
