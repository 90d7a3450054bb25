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
