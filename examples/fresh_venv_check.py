"""Run a bundle in a fresh virtual environment holding only numpy and onnxruntime.

    python examples/fresh_venv_check.py BUNDLE RECORDING.csv [--venv DIR]

Creates the environment (``pip install numpy onnxruntime``; nothing else, so an import
of scipy, scikit-learn, torch, pyarrow or the service would fail) and there, with nothing
of this repository on the path: unzips the bundle into an empty folder, imports the
bundle's own ``transient_runtime.py``, detects on the CSV recording (read with its
``read_csv``), and scores the bundle's test vectors with onnxruntime on ``model.onnx``.
Prints one JSON object: the detections, the largest ONNX
score difference, and the modules the child imported beyond the standard library.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import venv
from pathlib import Path

CHILD = r"""
import json, sys, tempfile, zipfile
import numpy as np

bundle, csv = sys.argv[1], sys.argv[2]
folder = tempfile.mkdtemp()
with zipfile.ZipFile(bundle) as z:
    z.extractall(folder)
sys.path.insert(0, folder)
import transient_runtime as tr

detector = tr.load(folder)
data = tr.read_csv(csv)
fired = detector.detect(data)
scores = detector.scan(data)

import onnxruntime
with open(f"{folder}/model.onnx", "rb") as f:
    model = f.read()
vectors = tr.read_test_vectors(folder)
windows = vectors["windows"]
n, c, l = len(windows), len(detector.channels), detector.window_length
batch = windows.reshape(n, c, l).transpose(0, 2, 1).astype(np.float32)
session = onnxruntime.InferenceSession(model, providers=["CPUExecutionProvider"])
onnx_scores = session.run(None, {"windows": batch})[0]
third_party = sorted({m.split(".")[0] for m in sys.modules} - set(sys.stdlib_module_names)
                     - {"transient_runtime", "__main__"})
print(json.dumps({
    "detections": [{"index": int(s), "t": float(s / detector.sample_rate_hz),
                    "score": float(scores[s])} for s in fired],
    "onnx_max_abs_diff": float(np.max(np.abs(onnx_scores - vectors["scores"]))) if n else 0.0,
    "test_vectors": int(n),
    "modules": third_party,
}))
"""


def make_venv(directory: Path) -> Path:
    venv.EnvBuilder(with_pip=True, clear=True).create(directory)
    python = directory / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "install", "-q", "numpy", "onnxruntime"],
                   check=True, capture_output=True)
    return python


def run(bundle: Path, recording: Path, python: Path) -> dict:
    done = subprocess.run([str(python), "-c", CHILD, str(bundle), str(recording)],
                          capture_output=True, text=True, check=False,
                          env={"PATH": "/usr/bin:/bin"})
    if done.returncode != 0:
        raise RuntimeError(done.stderr)
    return json.loads(done.stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bundle", type=Path)
    parser.add_argument("recording", type=Path)
    parser.add_argument("--venv", type=Path, help="reuse or create the environment here")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        directory = args.venv or Path(scratch) / "venv"
        python = directory / "bin" / "python"
        if not python.exists():
            python = make_venv(directory)
        print(json.dumps(run(args.bundle.resolve(), args.recording.resolve(), python),
                         indent=1))


if __name__ == "__main__":
    sys.exit(main())
