"""The remote commands against a real ``transient serve`` reproduce the demo's result:
``transient demo --url`` runs its flow on the service, then ``transient simulate`` +
``upload`` + ``jobs submit --wait`` + ``models download`` do the same by hand; the two
jobs select the same detector with the same figures, and the bundles hold the same model."""

from __future__ import annotations

import json
import re
import subprocess
import zipfile
from pathlib import Path

from api.client import Client
from core.bundle import read_bundle
from tests.api.helpers import TRANSIENT
from tests.api.served import serving


def transient(*args: str, env: dict, cwd: Path | None = None) -> str:
    done = subprocess.run([TRANSIENT, *args], capture_output=True, text=True, timeout=900,
                          env=env, cwd=cwd)
    assert done.returncode == 0, f"transient {' '.join(args)}:\n{done.stdout}{done.stderr}"
    return done.stdout + done.stderr


def test_upload_submit_wait_download_reproduce_the_demo(tmp_path):
    data = tmp_path / "snap-data"
    with serving(tmp_path / "svc") as served:
        env = served.env
        transient("demo", "--url", served.url, "--key-file", str(served.data_dir / "api-key"),
                  "--data-dir", str(tmp_path / "demo"), env=env)
        transient("simulate", "--motion", "snap", "--out", str(data), env=env)
        out = transient("upload", str(data), "--dataset", "snap-mine", env=env)
        assert "created dataset snap-mine" in out and "60 recording(s) added" in out, out
        again = transient("upload", str(data), "--dataset", "snap-mine", env=env)
        assert "0 recording(s) added, 60 already there" in again, again

        submitted = transient("jobs", "submit", "--dataset", "snap-mine", "--event", "snap",
                              "--profile", "quick", "--wait", "--json",
                              str(tmp_path / "mine.json"), env=env)
        for stage in ("channels", "npost", "npre", "svm_coarse", "svm_refine", "final"):
            assert re.search(rf"{stage}\s.*done", submitted), submitted
        assert "registered snap version 1" in submitted, submitted
        transient("models", "download", "snap@1", "--out", str(tmp_path / "mine.zip"), env=env)
        transient("models", "download", "snap", env=env, cwd=tmp_path)  # the newest
        listed = transient("jobs", "list", env=env)
        assert listed.count("succeeded") == 2, listed
        with Client(served.url, served.key) as client:
            demo_job = next(j for j in client.jobs() if j.model_name == "snap-demo")
            demo = client.job_result(demo_job.id)
    mine = json.loads((tmp_path / "mine.json").read_text())
    assert mine["selected"] == demo["selected"]
    assert mine.get("split") == demo.get("split") and mine["stages"] == demo["stages"]
    assert (tmp_path / "snap-v1.zip").read_bytes() == (tmp_path / "mine.zip").read_bytes()
    demo_bundle = tmp_path / "demo" / "out" / "snap-demo-v1.zip"
    for bundle in (demo_bundle, tmp_path / "mine.zip"):
        read_bundle(bundle)  # runs with the bundle alone
    with zipfile.ZipFile(demo_bundle) as a, zipfile.ZipFile(tmp_path / "mine.zip") as b:
        assert a.read("model.npz") == b.read("model.npz")
    s = mine["selected"]
    print(f"remote CLI = demo: {s['kind']} on {s['channels']}, npre {s['npre']} npost "
          f"{s['npost']}, validation stream {s['validation']['stream']}")
