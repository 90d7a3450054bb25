"""A bundle unzipped into an empty folder runs with numpy alone (SPEC §4): README.txt's
snippet as written and a streaming loop over three recordings, in a fresh venv holding
only numpy, trigger on the samples `transient detect` reports and the job's stream replay
counted, one per event in mode ``first``, for every kind."""

from __future__ import annotations

import ast
import csv
import json
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

import core.runtime
from core.bundle import write_bundle
from core.config import DetectorConfig, Settings
from core.fitting import FitResult, fit_detector
from core.simulation import simulate

TRANSIENT = str(Path(sys.executable).with_name("transient"))
KINDS = ("ls", "boost", "primal_svm", "dual_svm", "rnn")
# cheap configurations that hit at least three validation events on this simulation
PARAMS = {"dual_svm": {"length_scale": 200.0, "P": 100.0},
          "rnn": {"max_epochs": 40, "hidden_size": 4}}
CLEAN_ENV = {"PATH": "/usr/bin:/bin", "LC_ALL": "C.UTF-8"}

STREAM = """
import csv, json, sys
import transient_runtime as tr

detector = tr.load(sys.argv[1])              # the zip this time
triggers = []
for path in sys.argv[2:]:                    # three recordings, one stream each
    detector.reset()
    with open(path, newline="") as f:
        triggers.append([n for n, row in enumerate(csv.DictReader(f)) if detector.push(row)])
print(json.dumps(triggers))
"""


def test_the_runtime_imports_numpy_and_the_standard_library_only():
    tree = ast.parse(Path(core.runtime.__file__).read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            assert node.level == 0, "a relative import would not run outside the package"
            imported.add(node.module.split(".")[0])
        elif isinstance(node, ast.Import):
            imported.update(alias.name.split(".")[0] for alias in node.names)
    assert imported - set(sys.stdlib_module_names) == {"numpy"}


@pytest.fixture(scope="module")
def fresh_python(tmp_path_factory) -> Path:
    """A new virtual environment with numpy and nothing else (no system site packages)."""
    directory = tmp_path_factory.mktemp("fresh") / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(directory)], check=True)
    python = directory / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "install", "-q", "numpy"], check=True,
                   capture_output=True)
    listed = subprocess.run([str(python), "-m", "pip", "list", "--format=json"], check=True,
                            capture_output=True, text=True).stdout
    assert {p["name"] for p in json.loads(listed)} - {"pip", "setuptools"} == {"numpy"}
    return python


@pytest.fixture(scope="module")
def snap():
    return simulate("snap", parts=4, per_part=3, seed=4)


def fitted(snap, kind: str) -> FitResult:
    config = DetectorConfig(kind, ("Fz", "Tx"), npre=8, npost=2, params=PARAMS.get(kind, {}))
    # no test set: the three validation recordings stay those the PARAMS were chosen on
    settings = Settings(mining_iterations=2, arming_s=0.02, test_fraction=0.0)
    return fit_detector(snap, "snap", config, settings, seed=0)


def readme_snippet(readme: str) -> str:
    """The indented code block after "runs as written:"."""
    after = readme.split("runs as written:", 1)[1].splitlines()[1:]
    block = []
    for line in after:
        if line and not line.startswith("    "):
            break
        block.append(line)
    return textwrap.dedent("\n".join(block)).strip() + "\n"


def write_csv(path: Path, channels, recording) -> None:
    """The recording's columns of ``channels`` only, a header row naming them."""
    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(channels)
        for row in recording.data[:, [recording.channels.index(c) for c in channels]]:
            out.writerow([repr(float(v)) for v in row])


def run_snippet(python: Path, folder: Path) -> tuple[list[int], list[int]]:
    done = subprocess.run([str(python), "-c", (folder / "snippet.py").read_text()], cwd=folder,
                          env=CLEAN_ENV, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    (listed,) = [json.loads(x.split(":", 1)[1]) for x in lines if x.startswith("detections:")]
    pushed = [int(x.rsplit(" ", 1)[1]) for x in lines if x.startswith("trigger at sample")]
    return listed, pushed


def cli_detect(bundle: Path, path: Path, events: list[dict]) -> list[int]:
    command = [TRANSIENT, "detect", str(bundle), str(path), "--events", json.dumps(events),
               "--json"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode < 0:
        # on a loaded shared machine the CLI process was seen, rarely (about 1 run in 70),
        # to die of SIGABRT; its cause is not found. Run it again once, so that a crash is
        # told apart from a wrong answer, which still fails
        done = subprocess.run(command, capture_output=True, text=True)
    assert done.returncode == 0, (done.returncode, done.stderr)
    found = json.loads(done.stdout)
    assert found["stream"]["hits"] == 1 and found["stream"]["false_alarms"] == 0
    return [d["index"] for d in found["detections"]]


@pytest.mark.parametrize("kind", KINDS)
def test_an_unzipped_bundle_runs_as_the_readme_says_in_a_fresh_numpy_venv(
        snap, kind, fresh_python, tmp_path):
    result = fitted(snap, kind)
    det = result.detector
    assert (det.mode, det.arming) == ("first", 5)  # one event per recording: mode first
    hit = [o for o in result.replay if o.hits and not o.false_alarms][:3]
    assert len(hit) == 3, [(o.name, o.detections) for o in result.replay]
    bundle = tmp_path / "snap-v1.zip"
    manifest = {"model": {"name": "snap", "version": 1},
                "replay": {"label": "snap", "mode": "first", "tolerance": 2, "max_delay": 25}}
    write_bundle(det, bundle, manifest=manifest)
    folder = tmp_path / "unzipped"
    folder.mkdir()
    with zipfile.ZipFile(bundle) as zf:
        zf.extractall(folder)
        members = zf.namelist()
    assert {"transient_runtime.py", "README.txt", "manifest.json", "model.npz"} <= set(members)
    readme = (folder / "README.txt").read_text()
    assert "recording.csv" in readme and "transient_runtime" in readme
    (folder / "snippet.py").write_text(readme_snippet(readme))
    recordings = {r.name: r for r in snap.recordings}
    paths = []
    for k, outcome in enumerate(hit):
        rec = recordings[outcome.name]
        events = [{"label": "snap", "index": int(e)} for e in rec.event_indices("snap")]
        write_csv(folder / "recording.csv", det.channels, rec)  # the file the snippet reads
        listed, pushed = run_snippet(fresh_python, folder)
        assert listed == pushed == outcome.detections
        assert len(outcome.detections) == len(events) == 1  # one per event
        assert cli_detect(bundle, folder / "recording.csv", events) == outcome.detections
        paths.append(tmp_path / f"rec{k}.csv")
        write_csv(paths[-1], list(reversed(det.channels)), rec)  # by name, any order
    streamed = subprocess.run([str(fresh_python), "-c", STREAM, str(bundle), *map(str, paths)],
                              cwd=folder, env=CLEAN_ENV, capture_output=True, text=True)
    assert streamed.returncode == 0, streamed.stderr
    assert json.loads(streamed.stdout) == [o.detections for o in hit]
    scores = subprocess.run(
        [str(fresh_python), "-c", "import json, transient_runtime as tr; d = tr.load('.');"
         "print(json.dumps(d.scan(tr.read_csv('recording.csv')).tolist()))"],
        cwd=folder, env=CLEAN_ENV, capture_output=True, text=True, check=True).stdout
    np.testing.assert_allclose(np.array(json.loads(scores), dtype=float),
                               det.scan(recordings[hit[-1].name].data), rtol=1e-12)
