"""kill -9 the embedded service during concurrent uploads, many times: afterwards every
recording row's blobs exist and hash to their names, every listed recording is complete
and fetchable, and a sweep removes exactly the orphans (nothing referenced)."""

from __future__ import annotations

import hashlib
import io
import os
import random
import signal
import threading
import time

import httpx
import numpy as np

from api.datasets.service import referenced_blobs
from api.db import make_engine, make_sessionmaker
from api.storage import ArtifactStore
from tests.api.helpers import free_port, start, stop

ROUNDS = 6
UPLOADS_PER_ROUND = 5
HEADER = "t,Fx,Fy,Fz,Tx,Ty,Tz\n"


_BASE: list[str] = []


def big_csv(seed: int) -> tuple[bytes, int]:
    """A ~5 MB 6-channel CSV with distinct content and row count; (body, rows)."""
    if not _BASE:
        rng = np.random.default_rng(0)
        data = np.column_stack([np.arange(80_000) / 250.0, rng.normal(size=(80_000, 6))])
        out = io.StringIO()
        np.savetxt(out, data, fmt="%.6f", delimiter=",")
        _BASE.extend(out.getvalue().splitlines())
    n = 70_000 + seed  # distinct row counts: a partial row count would not match
    first = f"0.000000,{seed}.0,0,0,0,0,0"
    return (HEADER + first + "\n" + "\n".join(_BASE[1:n]) + "\n").encode(), n


def sha256_file(path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(1 << 20):
            digest.update(chunk)
    return digest.hexdigest()


def test_kill_9_during_concurrent_uploads_many_times(tmp_path):
    began = time.monotonic()
    rng = random.Random(20261214)
    data_dir, port = tmp_path / "data", free_port()
    base = f"http://127.0.0.1:{port}"
    expected: dict[str, int] = {}  # content sha256 -> rows of that upload
    completed: dict[str, str] = {}  # content sha256 -> recording id answered 201
    started = 0
    dataset = None
    seed = 0
    lock = threading.Lock()
    for _ in range(ROUNDS):
        t0 = time.monotonic()
        process = start(data_dir, port)
        t1 = time.monotonic()
        key = (data_dir / "api-key").read_text().strip()
        auth = {"Authorization": f"Bearer {key}"}
        if dataset is None:
            dataset = httpx.post(f"{base}/v1/datasets", headers=auth,
                                 json={"name": "kill"}).json()["id"]
        bodies = []
        for _ in range(UPLOADS_PER_ROUND):
            seed += 1
            body, rows = big_csv(seed)
            sha = hashlib.sha256(body).hexdigest()
            expected[sha] = rows
            bodies.append((sha, body))

        def send(sha: str, body: bytes, auth=auth, dataset=dataset) -> None:
            try:
                answer = httpx.post(
                    f"{base}/v1/datasets/{dataset}/recordings", headers=auth,
                    data={"group": f"g{sha[:4]}", "events": '[{"label": "snap", "index": 120}]'},
                    files={"file": (f"{sha[:8]}.csv", io.BytesIO(body), "text/csv")},
                    timeout=30)
            except httpx.HTTPError:
                return  # the server died mid-request, as intended
            assert answer.status_code in (200, 201), answer.text
            with lock:
                completed[sha] = answer.json()["id"]

        threads = [threading.Thread(target=send, args=b, daemon=True) for b in bodies]
        for thread in threads:
            thread.start()
            started += 1
        time.sleep(rng.uniform(0.05, 1.2))
        os.kill(process.pid, signal.SIGKILL)
        process.wait(10)
        for thread in threads:
            thread.join(40)
            assert not thread.is_alive()
        print(f"round: start {t1 - t0:.1f} s, uploads+kill {time.monotonic() - t1:.1f} s")

    # the invariants, with the service up again (its start-up sweep keeps young orphans)
    process = start(data_dir, port)
    try:
        key = (data_dir / "api-key").read_text().strip()
        auth = {"Authorization": f"Bearer {key}"}
        with httpx.Client(base_url=base, headers=auth, timeout=60) as client:
            listed = client.get(f"/v1/datasets/{dataset}/recordings")
            assert listed.status_code == 200, listed.text
            recordings = listed.json()
            for rec in recordings:
                assert rec["sha256"] in expected, rec
                assert rec["n_samples"] == expected[rec["sha256"]], rec  # nothing partial
                assert client.get(f"/v1/recordings/{rec['id']}").status_code == 200
                plot = client.get(f"/v1/recordings/{rec['id']}/plot")
                assert plot.status_code == 200, plot.text[:300]
            listed_shas = {rec["sha256"] for rec in recordings}
            # every upload answered 201/200 is visible (it was committed before answering)
            lost = set(completed) - listed_shas
            assert not lost, f"answered 201 but lost by the kill: {lost}"
            assert all(completed[s] in {r["id"] for r in recordings} for s in completed)
    finally:
        stop(process)

    store = ArtifactStore(data_dir / "artifacts")
    blobs = {p.name: p for p in store.root.glob("??/*") if p.is_file()}
    for name, path in blobs.items():
        assert sha256_file(path) == name, f"{path} does not hash to its name"
    engine = make_engine(f"sqlite:///{data_dir / 'transient.db'}")
    try:
        with make_sessionmaker(engine)() as session:
            referenced = referenced_blobs(session)
    finally:
        engine.dispose()
    missing = referenced - set(blobs)
    assert not missing, f"rows name blobs that are not stored: {missing}"
    orphans = set(blobs) - referenced
    temps = [p.name for p in store.tmp_dir.iterdir()]
    removed = store.sweep(referenced, older_than_s=0)
    assert not (set(removed) & referenced), "the sweep removed a referenced blob"
    assert set(r for r in removed if not r.startswith("tmp/")) == orphans
    left = {p.name for p in store.root.glob("??/*") if p.is_file()}
    assert left == referenced, (left ^ referenced)
    assert not list(store.tmp_dir.iterdir())
    print(f"\nkill-uploads: rounds={ROUNDS} uploads_started={started} "
          f"uploads_completed={len(completed)} recordings_listed={len(listed_shas)} "
          f"orphan_blobs_swept={len(orphans)} temp_files_swept={len(temps)} "
          f"blobs_verified={len(blobs)} elapsed_s={time.monotonic() - began:.1f}")
