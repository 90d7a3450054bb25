"""Helpers of the API tests: CSV bodies, uploads, row and blob counts, the service."""

from __future__ import annotations

import io
import json
import signal
import socket
import subprocess
import sys
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

import httpx
import numpy as np
from sqlalchemy import func, select

from api.db import Recording, make_engine

HEADER = "t,Fx,Fy,Fz\n"


def csv_bytes(n: int = 200, *, seed: int = 0, rate: float = 250.0) -> bytes:
    rng = np.random.default_rng(seed)
    rows = [f"{k / rate:.6f},{a:.6f},{b:.6f},{c:.6f}" for k, (a, b, c) in
            enumerate(rng.normal(size=(n, 3)))]
    return (HEADER + "\n".join(rows) + "\n").encode()


def upload(client, auth, dataset_id, body: bytes, *, name="part01_rec1.csv", group="part01",
           events='[{"label": "snap", "index": 120}]', extra=None):
    data = {"group": group, "events": events, **(extra or {})}
    return client.post(f"/v1/datasets/{dataset_id}/recordings", headers=auth, data=data,
                       files={"file": (name, io.BytesIO(body), "application/octet-stream")})


def counts(app) -> tuple[int, int]:
    """(recording rows, stored blobs) — what bad input must not change."""
    engine = make_engine(app.state.settings.effective_database_url)
    with engine.connect() as c:
        rows = c.scalar(select(func.count()).select_from(Recording))
    engine.dispose()
    root = app.state.store.root
    blobs = sum(1 for p in root.glob("??/*") if p.is_file())
    return rows, blobs


def folder_zip(folder: Path, mutate: Callable[[list], None] | None = None) -> bytes:
    """A zip of a folder-format directory; ``mutate`` may change its labels first."""
    labels = json.loads((folder / "labels.json").read_text())
    if mutate is not None:
        mutate(labels)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("labels.json", json.dumps(labels))
        for entry in labels:
            z.write(folder / entry["file"], entry["file"])
    return buffer.getvalue()


TRANSIENT = str(Path(sys.executable).with_name("transient"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(data_dir: Path, port: int, log: Path | None = None,
          timeout_s: float = 60) -> subprocess.Popen:
    """``transient serve`` on ``port``; its output goes to pipes that :func:`stop` reads,
    or to the file ``log`` for a long run (an unread pipe fills and blocks the service)."""
    sink = open(log, "w") if log is not None else subprocess.PIPE
    process = subprocess.Popen([TRANSIENT, "serve", "--port", str(port), "--data-dir",
                                str(data_dir)], stdout=sink, stderr=sink, text=True)
    if log is not None:
        sink.close()  # the child has its own copy
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            output = process.stderr.read() if log is None else log.read_text()
            raise AssertionError(f"serve exited: {output}")
        try:
            if httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=1).status_code == 200:
                return process
        except httpx.TransportError:
            time.sleep(0.2)
    process.kill()
    raise AssertionError(f"serve did not come up within {timeout_s} s")


def stop(process: subprocess.Popen) -> str:
    process.send_signal(signal.SIGTERM)
    try:
        _, err = process.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        process.kill()
        _, err = process.communicate()
    return err
