"""The ``transient`` command line, run as a user runs it: real subprocesses."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.bundle import read_bundle
from core.recordings import load_folder

# the console script installed beside this interpreter, as `pip install -e .` puts it
TRANSIENT = [str(Path(sys.executable).with_name("transient"))]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*TRANSIENT, *args], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def snap_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "snap"
    done = run("simulate", "--motion", "snap", "--parts", "6", "--per-part", "3",
               "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert "wrote 18 recordings of 6 parts" in done.stderr
    return out


def test_simulate_writes_the_folder_format(snap_dir):
    dataset = load_folder(snap_dir)
    assert len(dataset) == 18 and len(dataset.groups) == 6
    assert all(len(r.event_indices("snap")) == 1 for r in dataset)


def test_fit_prints_the_stream_replay_and_writes_bundle_and_json(snap_dir, tmp_path):
    bundle, summary = tmp_path / "model.zip", tmp_path / "result.json"
    done = run("fit", str(snap_dir), "--event", "snap", "--kind", "ls", "--channels", "Fz,Ty",
               "--npre", "8", "--npost", "2", "--out", str(bundle), "--json", str(summary))
    assert done.returncode == 0, done.stderr
    assert "stream replay" in done.stdout and "threshold baseline" in done.stdout
    selected = json.loads(summary.read_text())
    assert selected["channels"] == ["Fz", "Ty"] and selected["npost"] == 2
    stream = selected["validation"]["stream"]
    assert f"{stream['hits']} hits" in done.stdout.replace("\n", " ")
    detector, manifest = read_bundle(bundle)
    assert manifest["validation"] == selected["validation"]
    recording = load_folder(snap_dir).recordings[0]
    assert np.isfinite(detector.scan(recording.data)[-1])


def test_fit_reports_bad_input_in_one_line(snap_dir, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(snap_dir, broken)
    labels = json.loads((broken / "labels.json").read_text())
    labels[2]["events"][0]["index"] = 10**6
    (broken / "labels.json").write_text(json.dumps(labels))
    done = run("fit", str(broken), "--event", "snap")
    assert done.returncode == 2
    assert "labels.json" in done.stderr and "[2].events[0].index" in done.stderr
    assert "Traceback" not in done.stderr
    unknown = run("fit", str(snap_dir), "--event", "snap", "--channels", "Fw")
    assert unknown.returncode == 2 and "unknown channels ['Fw']" in unknown.stderr
    bad_param = run("fit", str(snap_dir), "--event", "snap", "--kind", "ls", "--param", "P=1")
    assert bad_param.returncode == 2 and "P" in bad_param.stderr


def test_train_is_identical_on_one_and_two_workers_and_writes_its_outputs(snap_dir, tmp_path):
    outputs = {}
    for workers in ("1", "2"):
        summary = tmp_path / f"summary{workers}.json"
        done = run("train", str(snap_dir), "--event", "snap", "--profile", "quick",
                   "--workers", workers, "--json", str(summary),
                   "--out", str(tmp_path / f"model{workers}.zip"),
                   "--report", str(tmp_path / f"report{workers}.html"))
        assert done.returncode == 0, done.stderr
        assert "Selected detector" in done.stdout and "stream replay" in done.stdout
        assert "channels" in done.stderr and "final" in done.stderr  # the progress bars
        result = json.loads(summary.read_text())
        assert result.pop("timings")["workers"] == int(workers)
        outputs[workers] = result
    assert json.dumps(outputs["1"], sort_keys=True) == json.dumps(outputs["2"], sort_keys=True)
    result = outputs["2"]
    assert [s["name"] for s in result["stages"]] == ["channels", "npost", "npre", "svm",
                                                     "selection"]
    detector, manifest = read_bundle(tmp_path / "model2.zip")
    assert manifest["validation"] == result["selected"]["validation"]
    assert list(detector.channels) == result["selected"]["channels"]
    assert manifest["provenance"]["config"]["profile"] == "quick"
    html = (tmp_path / "report2.html").read_text()
    assert html.lstrip().lower().startswith("<!doctype html") and "data:image/png;base64" in html


def test_train_refuses_unknown_events_and_bad_worker_counts(snap_dir):
    done = run("train", str(snap_dir), "--event", "slide", "--profile", "quick")
    assert done.returncode == 2 and "no event labelled 'slide'" in done.stderr
    done = run("train", str(snap_dir), "--event", "snap", "--workers", "0")
    assert done.returncode == 2 and "--workers" in done.stderr


def test_evaluate_equals_the_jobs_test_replay_and_runs_on_new_recordings(snap_dir, tmp_path):
    bundle, summary = tmp_path / "model.zip", tmp_path / "summary.json"
    done = run("train", str(snap_dir), "--event", "snap", "--profile", "quick",
               "--json", str(summary), "--out", str(bundle))
    assert done.returncode == 0, done.stderr
    result = json.loads(summary.read_text())
    test_groups = result["split"]["test"]
    assert test_groups and result["selected"]["test"]["stream"]["recordings"] > 0
    args = [arg for g in test_groups for arg in ("--group", g)]
    evaluation = tmp_path / "evaluation.json"
    done = run("evaluate", str(bundle), str(snap_dir), *args, "--json", str(evaluation))
    assert done.returncode == 0, done.stderr
    replay = json.loads(evaluation.read_text())
    assert replay["totals"] == result["selected"]["test"]["stream"]
    assert {r["group"] for r in replay["recordings"]} == set(test_groups)
    assert f"{replay['totals']['hits']} hits" in done.stdout.replace("\n", " ")
    for r in replay["recordings"]:
        assert r["hits"] + r["misses"] == r["events"] == 1
        assert len(r["delays_ms"]) == r["hits"]
        assert len(r["detections"]) == r["hits"] + r["false_alarms"]

    fresh = tmp_path / "fresh"
    done = run("simulate", "--motion", "snap", "--parts", "2", "--per-part", "2", "--seed",
               "7", "--out", str(fresh))
    assert done.returncode == 0, done.stderr
    done = run("evaluate", str(bundle), str(fresh), "--json", str(evaluation))
    assert done.returncode == 0, done.stderr
    totals = json.loads(evaluation.read_text())["totals"]
    assert totals["recordings"] == 4 and totals["hits"] + totals["misses"] == 4


def test_evaluate_reports_bad_input_in_one_line(snap_dir, tmp_path):
    bundle = tmp_path / "model.zip"
    done = run("fit", str(snap_dir), "--event", "snap", "--kind", "ls", "--out", str(bundle))
    assert done.returncode == 0, done.stderr
    done = run("evaluate", str(bundle), str(snap_dir), "--group", "nowhere")
    assert done.returncode == 2 and "nowhere" in done.stderr
    done = run("evaluate", str(tmp_path / "missing.zip"), str(snap_dir))
    assert done.returncode == 2 and "Traceback" not in done.stderr
