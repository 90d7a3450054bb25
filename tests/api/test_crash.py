"""Crashes between storing and committing leave no visible recording and no orphan."""

from __future__ import annotations

import hashlib
import os
import signal
import threading
import time

import httpx

from api.datasets import service as datasets
from api.db import make_sessionmaker
from api.uploads.multipart import UploadedFile
from tests.api.helpers import counts, csv_bytes, free_port, start, stop, upload


def test_a_crash_after_storing_but_before_commit_is_invisible_and_swept(service):
    app, client, auth, _ = service
    ds = client.post("/v1/datasets", headers=auth, json={"name": "d"}).json()["id"]
    store, body = app.state.store, csv_bytes(seed=9)
    temp, handle = store.new_temp()
    with handle:
        handle.write(body)
    uploaded = UploadedFile(temp, hashlib.sha256(body).hexdigest(), len(body), "x.csv",
                            "text/csv")
    session = make_sessionmaker(app.state.engine)()
    dataset = session.get(datasets.Dataset, ds)
    datasets.ingest_upload(session, store, dataset, uploaded, {"group": "g", "events": "[]"})
    session.rollback()  # the process dies here: files written, row never committed
    session.close()
    assert client.get(f"/v1/datasets/{ds}/recordings", headers=auth).json() == []
    assert counts(app) == (0, 2)  # the raw upload and its array, unreferenced
    with make_sessionmaker(app.state.engine)() as s:
        removed = store.sweep(datasets.referenced_blobs(s), older_than_s=0)
    assert len(removed) == 2 and counts(app) == (0, 0)
    again = upload(client, auth, ds, body)  # the same content uploads cleanly afterwards
    assert again.status_code == 201 and counts(app) == (1, 2)


def test_kill_9_during_an_upload_leaves_nothing_visible_after_restart(tmp_path):
    data_dir, port = tmp_path / "data", free_port()
    process = start(data_dir, port)
    key = (data_dir / "api-key").read_text().strip()
    base, auth = f"http://127.0.0.1:{port}", {"Authorization": f"Bearer {key}"}
    ds = httpx.post(f"{base}/v1/datasets", headers=auth, json={"name": "d"}).json()["id"]
    boundary = "killboundary"
    head = (f"--{boundary}\r\nContent-Disposition: form-data; name=\"group\"\r\n\r\ng\r\n"
            f"--{boundary}\r\nContent-Disposition: form-data; name=\"file\"; "
            f"filename=\"big.csv\"\r\nContent-Type: text/csv\r\n\r\nt,a\r\n").encode()
    sent = threading.Event()

    def body():
        yield head
        for k in range(10_000):
            yield f"{k / 250:.3f},{k}\n".encode() * 100
            if k == 20:
                sent.set()
            time.sleep(0.01)

    def send():
        try:
            httpx.post(f"{base}/v1/datasets/{ds}/recordings", headers={
                **auth, "Content-Type": f"multipart/form-data; boundary={boundary}"},
                content=body(), timeout=30)
        except httpx.HTTPError:
            pass  # the server died mid-request, as intended

    sender = threading.Thread(target=send, daemon=True)
    sender.start()
    assert sent.wait(20)
    time.sleep(0.3)
    os.kill(process.pid, signal.SIGKILL)
    process.wait(10)
    sender.join(30)
    partial = list((data_dir / "artifacts" / "tmp").iterdir())
    assert partial, "the upload should have been streaming to a temp file"
    again = start(data_dir, port)
    try:
        assert httpx.get(f"{base}/v1/datasets/{ds}/recordings", headers=auth).json() == []
    finally:
        stop(again)
    from api.storage import ArtifactStore

    store = ArtifactStore(data_dir / "artifacts")
    store.sweep(set(), older_than_s=0)
    assert not list(store.tmp_dir.iterdir())
    assert not [p for p in store.root.glob("??/*") if p.is_file()]
