"""End to end: a real ``transient serve`` process on a free port, driven over HTTP."""

from __future__ import annotations

import io
import signal
import socket
import stat
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from core.recordings import write_folder
from core.simulation import simulate

TRANSIENT = str(Path(sys.executable).with_name("transient"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(data_dir: Path, port: int) -> subprocess.Popen:
    process = subprocess.Popen([TRANSIENT, "serve", "--port", str(port), "--data-dir",
                                str(data_dir)], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise AssertionError(f"serve exited: {process.stderr.read()}")
        try:
            if httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=1).status_code == 200:
                return process
        except httpx.TransportError:
            time.sleep(0.2)
    process.kill()
    raise AssertionError("serve did not come up within 60 s")


def stop(process: subprocess.Popen) -> str:
    process.send_signal(signal.SIGTERM)
    try:
        _, err = process.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        process.kill()
        _, err = process.communicate()
    return err


@pytest.fixture
def recording_csv(tmp_path) -> tuple[bytes, int]:
    dataset = simulate("snap", parts=2, per_part=1, seed=3)
    write_folder(dataset.recordings[:1], tmp_path / "sim")
    rec = dataset.recordings[0]
    return (tmp_path / "sim" / f"{rec.name}.csv").read_bytes(), rec.events[0].index


def test_first_start_creates_a_key_and_an_upload_round_trips(tmp_path, recording_csv):
    body, event = recording_csv
    data_dir, port = tmp_path / "data", free_port()
    process = start(data_dir, port)
    try:
        key_file = data_dir / "api-key"
        assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
        key = key_file.read_text().strip()
        base, auth = f"http://127.0.0.1:{port}", {"Authorization": f"Bearer {key}"}
        assert httpx.get(f"{base}/readyz").json() == {"status": "ready"}
        assert httpx.get(f"{base}/v1/datasets").status_code == 401
        ds = httpx.post(f"{base}/v1/datasets", headers=auth, json={"name": "snap"})
        assert ds.status_code == 201
        uploaded = httpx.post(
            f"{base}/v1/datasets/{ds.json()['id']}/recordings", headers=auth,
            data={"group": "part01", "events": f'[{{"label": "snap", "index": {event}}}]'},
            files={"file": ("part01_rec1.csv", io.BytesIO(body), "text/csv")})
        assert uploaded.status_code == 201, uploaded.text
        assert uploaded.json()["channels"] == ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"]
        listed = httpx.get(f"{base}/v1/datasets/{ds.json()['id']}/recordings", headers=auth)
        assert [r["id"] for r in listed.json()] == [uploaded.json()["id"]]
        # no client file name on disk: only content addresses under artifacts/
        names = {p.name for p in (data_dir / "artifacts").rglob("*") if p.is_file()}
        assert "part01_rec1.csv" not in names
    finally:
        err = stop(process)
    assert "api-key" in err
    # a restart keeps the database and the key, and says nothing about a new key
    again = start(data_dir, port)
    try:
        key = (data_dir / "api-key").read_text().strip()
        listed = httpx.get(f"http://127.0.0.1:{port}/v1/datasets",
                           headers={"Authorization": f"Bearer {key}"})
        assert [d["name"] for d in listed.json()] == ["snap"]
    finally:
        assert "created workspace" not in stop(again)
