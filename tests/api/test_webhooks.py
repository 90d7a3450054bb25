"""Webhooks (SPEC §5): notify_url checks, the secret, and delivery from the outbox by a
real ``transient serve`` to a real receiver on a free port — signature, a retry after a
500, and delivery after the service was killed between the job's end and delivery."""

from __future__ import annotations

import hashlib
import hmac
import json
import signal
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest
from sqlalchemy import func, select

from api.client import Client
from api.db import Job, WebhookDelivery
from api.webhooks.targets import TargetRefused, check_resolved, check_url
from core.recordings import write_folder
from tests.api.helpers import free_port
from tests.api.served import halt, launch, serving


# -- the checks -----------------------------------------------------------------------------
@pytest.mark.parametrize(("url", "allowed", "private", "refusal"), [
    ("https://hooks.example.com/transient", (), False, None),
    ("http://203.0.113.7:8080/x", (), True, None),
    ("ftp://hooks.example.com/x", (), False, "http:// or https://"),
    ("https:///nohost", (), False, "must name a host"),
    ("https://user:pw@hooks.example.com/", (), False, "user name or password"),
    ("https://hooks.example.com/" + "a" * 2040, (), False, "longer than 2048"),
    ("http://127.0.0.1:9000/", (), False, "non-public address"),
    ("http://[::1]/", (), False, "non-public address"),
    ("http://[::ffff:10.0.0.1]/", (), False, "non-public address"),
    ("http://169.254.169.254/latest/meta-data", (), False, "non-public address"),
    ("http://192.168.1.20/hook", (), False, "non-public address"),
    ("http://192.168.1.20/hook", (), True, None),
    ("http://127.0.0.1:9000/", ("127.0.0.1",), False, None),
    ("https://ci.example.com/", ("*.example.com",), False, None),
    ("https://example.org/", ("*.example.com",), False, "not in TRANSIENT_WEBHOOK_ALLOWED"),
    ("http://host:notaport/", (), False, "not a URL"),
])
def test_notify_url_checks(url, allowed, private, refusal):
    if refusal is None:
        check_url(url, allowed, private)
    else:
        with pytest.raises(TargetRefused, match=refusal):
            check_url(url, allowed, private)


def test_a_name_that_resolves_to_loopback_is_refused_at_delivery():
    check_url("http://localhost:9/", (), False)  # no lookup at submission
    with pytest.raises(TargetRefused, match="non-public"):
        check_resolved("http://localhost:9/", (), False)


def test_the_secret_is_shown_once_and_rotates(service):
    _, client, a, b = service
    assert client.get("/v1/webhooks/secret", headers=a).json()["configured"] is False
    first = client.post("/v1/webhooks/secret", headers=a)
    assert first.status_code == 201 and first.json()["secret"].startswith("whsec_")
    shown = client.get("/v1/webhooks/secret", headers=a).json()
    assert shown["configured"] is True and shown["secret"] is None
    second = client.post("/v1/webhooks/secret", headers=a).json()["secret"]
    assert second != first.json()["secret"]
    assert client.get("/v1/webhooks/secret", headers=b).json()["configured"] is False


@pytest.mark.parametrize(("url", "secret", "detail"), [
    ("ftp://example.com/x", True, "http:// or https://"),
    ("http://127.0.0.1:1/x", True, "non-public address"),
    ("https://example.com/" + "a" * 2100, True, "2048"),
    ("https://hooks.example.com/x", False, "POST /v1/webhooks/secret"),
])
def test_a_bad_notify_url_is_refused_and_stores_no_job(service, tiny_snap, tmp_path, url,
                                                       secret, detail):
    from tests.api.test_jobs import import_folder, submit

    app, client, a, _ = service
    dataset = import_folder(client, a, write_folder(tiny_snap.recordings, tmp_path / "d"))
    if secret:
        client.post("/v1/webhooks/secret", headers=a)
    answer = submit(client, a, dataset, notify_url=url)
    assert answer.status_code == 422, answer.text
    assert answer.headers["content-type"] == "application/problem+json"
    assert answer.json()["field"].endswith("notify_url") and detail in answer.json()["detail"]
    with app.state.engine.connect() as c:
        assert c.scalar(select(func.count()).select_from(Job)) == 0


def test_a_job_ending_adds_exactly_one_outbox_row_in_its_transition(service, tiny_snap,
                                                                   tmp_path):
    from tests.api.test_jobs import import_folder, submit

    app, client, a, _ = service
    dataset = import_folder(client, a, write_folder(tiny_snap.recordings, tmp_path / "d"))
    client.post("/v1/webhooks/secret", headers=a)
    job = submit(client, a, dataset, notify_url="https://hooks.example.com/t").json()
    assert client.get("/v1/webhooks/deliveries", headers=a).json() == []
    assert client.post(f"/v1/jobs/{job['id']}/cancel", headers=a).status_code == 200
    rows = client.get("/v1/webhooks/deliveries", headers=a).json()
    assert [(r["job_id"], r["status"], r["attempts"]) for r in rows] == [
        (job["id"], "pending", 0)]
    with app.state.engine.connect() as c:
        payload = c.scalar(select(WebhookDelivery.payload))
    assert json.loads(payload) == {"job_id": job["id"], "status": "cancelled", "model": None}


# -- delivery by a real service ---------------------------------------------------------------
class Receiver:
    """A webhook receiver on ``port``: answers each POST with the next of ``statuses``
    (then 200) and keeps (headers, body) of every one."""

    def __init__(self, port: int, statuses: list[int] | None = None) -> None:
        self.port, self.statuses = port, list(statuses or [])
        self.received: list[tuple[dict, bytes]] = []
        received, statuses_left = self.received, self.statuses

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):
                body = self.rfile.read(int(self.headers["Content-Length"]))
                received.append(({k.lower(): v for k, v in self.headers.items()}, body))
                self.send_response(statuses_left.pop(0) if statuses_left else 200)
                self.send_header("Content-Length", "0")
                self.end_headers()

            def log_message(self, *args):
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", port), Handler)
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/hooks/transient"

    def wait_for(self, count: int, timeout_s: float = 90) -> None:
        deadline = time.monotonic() + timeout_s
        while len(self.received) < count and time.monotonic() < deadline:
            time.sleep(0.1)
        assert len(self.received) >= count, f"received {len(self.received)} of {count}"

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


def _signed_by(secret: str, headers: dict, body: bytes) -> bool:
    expected = "sha256=" + hmac.new(secret.encode(), body, hashlib.sha256).hexdigest()
    return hmac.compare_digest(headers["x-transient-signature"], expected)


WEBHOOK_ENV = {"TRANSIENT_WEBHOOK_ALLOWED_HOSTS": "127.0.0.1",
               "TRANSIENT_WEBHOOK_RETRY_BASE_S": "0.5", "TRANSIENT_WORKERS": "1"}


def _cancelled_job(client: Client, folder: Path, notify_url: str) -> str:
    dataset = client.ensure_dataset("hooks")
    client.import_folder(dataset.id, folder)
    job = client.submit_job(dataset.id, "snap", profile="quick", notify_url=notify_url)
    return client.cancel_job(job.id).id


def _deliveries_settle(client: Client, job_id: str, done, timeout_s: float = 60):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        rows = client.webhook_deliveries(job_id)
        if rows and done(rows[0]):
            return rows[0]
        time.sleep(0.2)
    raise AssertionError(f"deliveries of {job_id}: {client.webhook_deliveries(job_id)}")


def test_signed_delivery_retried_after_a_500(tmp_path, tiny_snap):
    folder = write_folder(tiny_snap.recordings, tmp_path / "tiny")
    receiver = Receiver(free_port(), statuses=[500])
    try:
        with serving(tmp_path / "svc", WEBHOOK_ENV) as served, \
                Client(served.url, served.key) as client:
            secret = client.rotate_webhook_secret().secret
            job_id = _cancelled_job(client, folder, receiver.url)
            receiver.wait_for(2)
            row = _deliveries_settle(client, job_id, lambda r: r.status == "delivered")
    finally:
        receiver.close()
    (h1, b1), (h2, b2) = receiver.received[:2]
    assert b1 == b2 and json.loads(b1) == {"job_id": job_id, "status": "cancelled",
                                           "model": None}
    assert _signed_by(secret, h1, b1) and _signed_by(secret, h2, b2)
    assert h1["x-transient-delivery"] == h2["x-transient-delivery"] == row.id
    assert (h1["x-transient-attempt"], h2["x-transient-attempt"]) == ("1", "2")
    assert (row.attempts, row.last_status_code) == (2, 200)
    print(f"webhook: delivered at attempt {row.attempts} after a 500")


def test_delivered_after_the_service_is_killed_before_delivery(tmp_path, tiny_snap):
    folder = write_folder(tiny_snap.recordings, tmp_path / "tiny")
    port = free_port()  # nothing listens there yet: the receiver is down
    url = f"http://127.0.0.1:{port}/hooks/transient"
    env = {**WEBHOOK_ENV, "TRANSIENT_WEBHOOK_RETRY_BASE_S": "1"}
    served = launch(tmp_path / "svc", free_port(), env)
    try:
        with Client(served.url, served.key) as client:
            secret = client.rotate_webhook_secret().secret
            job_id = _cancelled_job(client, folder, url)
            failed = _deliveries_settle(client, job_id, lambda r: r.attempts >= 1
                                        and r.last_error is not None)
            assert failed.status == "pending" and "ConnectError" in failed.last_error
    finally:
        halt(served, signal.SIGKILL)
    receiver = Receiver(port)
    try:
        served = launch(served.data_dir, served.port, env)
        try:
            receiver.wait_for(1)
            with Client(served.url, served.key) as client:
                row = _deliveries_settle(client, job_id, lambda r: r.status == "delivered")
        finally:
            halt(served)
    finally:
        receiver.close()
    headers, body = receiver.received[0]
    assert json.loads(body) == {"job_id": job_id, "status": "cancelled", "model": None}
    assert _signed_by(secret, headers, body)
    assert row.attempts >= 2 and row.last_status_code == 200
    print(f"webhook: delivered after a SIGKILL and restart, attempt {row.attempts}")
