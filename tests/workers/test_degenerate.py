"""The degenerate (valid) settings of every stage: each stage as small as the ranges allow,
the SVM refinement with no new point at all. A job over HTTP on the embedded pool and on
Celery workers finishes with the same result as `transient train` — none waits forever
for a stage that has no unit."""

from __future__ import annotations

import json
import subprocess

import pytest

from core.recordings.folder import write_folder
from core.simulation import simulate
from tests.api.helpers import TRANSIENT
from tests.conftest import narrow

from .cluster import Cluster, without_timings, zip_folder

SETTINGS = {"seeds": 1, "mining_iterations": 1}
#: the smallest plan of each procedure: one channel per subset size, a two-value sweep,
#: one-point grids, a refined grid of one point (the coarse point itself: no unit), and an
#: RNN grown to n = 1 only
DEGENERATE = {
    "staged": {"n_max": 3, "max_channels": 1, "sweep_step": 50, "primal_P": [1.0],
               "dual_P": [1.0], "dual_l": [1.0], "refine_points": 1,
               "dual_refine_points": 1},
    "rnn": {"n_max": 1, "rnn_ratio": 1, "rnn_final_ratio": 1},
}


@pytest.fixture(scope="module")
def tiny_folder(tmp_path_factory):
    """5 groups × 2 recordings of the snap motion on three channels, as a folder."""
    folder = tmp_path_factory.mktemp("degenerate") / "snap"
    dataset = narrow(simulate("snap", parts=5, per_part=2, seed=4), ("Fz", "Tx", "Ty"))
    write_folder(dataset.recordings, folder)
    return folder


def train(folder, procedure: str, out) -> dict:
    subprocess.run([TRANSIENT, "train", str(folder), "--event", "snap", "--profile", "quick",
                    "--procedure", procedure, "--workers", "2", "--settings",
                    json.dumps(SETTINGS), "--stage-settings", json.dumps(DEGENERATE[procedure]),
                    "--json", str(out)], check=True, capture_output=True)
    return json.loads(out.read_text())


def served(c: Cluster, archive, procedure: str) -> dict:
    job_id = c.submit(c.import_dataset(archive, "snap"), procedure=procedure,
                      settings=SETTINGS, stage_settings=DEGENERATE[procedure])
    job = c.wait(job_id)
    assert job["status"] == "succeeded", (job, c.log("serve.log")[-3000:])
    assert job["progress"]["stage"] == "final"
    return c.result(job_id)


@pytest.mark.parametrize("procedure", ["staged", "rnn"])
def test_degenerate_settings_finish_alike_on_every_executor(procedure, cluster, tmp_path,
                                                            tiny_folder):
    reference = train(tiny_folder, procedure, tmp_path / "train.json")
    archive = zip_folder(tiny_folder, tmp_path / "snap.zip")
    if procedure == "staged":
        # the refined grids hold only the coarse points: the stage has no unit, and passes
        svm = next(t for t in reference["stages"] if t["name"] == "svm")["rows"]
        assert svm and all(r["grid"] == "coarse" for r in svm)
        assert "svm_refine" not in reference["timings"]["stages_s"]

    c = cluster()
    c.worker()
    celery = served(c, archive, procedure)
    assert without_timings(celery) == without_timings(reference)

    embedded = Cluster(tmp_path / "embedded", None, None, TRANSIENT_WORKERS="2").serve()
    try:
        local = served(embedded, archive, procedure)
    finally:
        embedded.close()
    assert without_timings(local) == without_timings(reference)
