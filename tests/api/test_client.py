"""``api.client``: problems as ApiError, retries only where they are safe, streamed files,
folder batches, the key's sources, and the progress ETA. The service is a real ``transient
serve``; the flaky servers are real HTTP servers on free ports that answer as told."""

from __future__ import annotations

import itertools
import json
import threading
from datetime import UTC, datetime, timedelta
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import httpx
import pytest

from api.client import ApiError, Client, CorruptDownload, default_key
from api.client.folder import FolderError, batches, read_entries
from api.jobs.service import eta_seconds
from core.recordings import write_folder
from tests.api.helpers import free_port
from tests.api.served import serving


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    with serving(tmp_path_factory.mktemp("client") / "svc") as served:
        yield served


def test_problems_raise_api_error_with_their_fields(served, tiny_snap, tmp_path):
    with Client(served.url, served.key) as client:
        dataset = client.create_dataset("errors")
        with pytest.raises(ApiError) as conflict:
            client.create_dataset("errors")
        assert conflict.value.status == 409 and conflict.value.title == "Conflict"
        client.import_folder(dataset.id, write_folder(tiny_snap.recordings, tmp_path / "d"))
        with pytest.raises(ApiError) as unknown:
            client.submit_job(dataset.id, "snapp", profile="quick")
        e = unknown.value
        assert (e.status, e.field) == (422, "event") and "snapp" in e.detail
        assert e.problem["type"] == "about:blank" and e.method == "POST"
        assert "422 Unprocessable content" in str(e) and "field event" in str(e)
        with pytest.raises(ApiError) as missing:
            client.job("no-such-job")
        assert missing.value.status == 404
        assert client.jobs() == []  # the refused submission stored nothing
    with Client(served.url, "not-a-key") as stranger, pytest.raises(ApiError) as denied:
        stranger.datasets()
    assert denied.value.status == 401


def test_upload_is_idempotent_by_content(served, tiny_snap, tmp_path):
    folder = write_folder(tiny_snap.recordings, tmp_path / "d")
    entry = read_entries(folder)[0]
    with Client(served.url, served.key) as client:
        dataset = client.create_dataset("single")
        seen: list[tuple[int, int | None]] = []
        first, created = client.upload_recording(
            dataset.id, folder / entry["file"], group=entry["group"], events=entry["events"],
            progress=lambda done, total: seen.append((done, total)))
        second, again = client.upload_recording(dataset.id, folder / entry["file"],
                                                group=entry["group"], events=entry["events"])
        assert (created, again) == (True, False) and first.id == second.id
        size = (folder / entry["file"]).stat().st_size
        assert seen[-1] == (size, size)
        assert [r.id for r in client.recordings(dataset.id)] == [first.id]


def test_folder_import_in_batches_is_all_there_and_resumable(served, tiny_snap, tmp_path):
    folder = write_folder(tiny_snap.recordings, tmp_path / "d")
    entries = read_entries(folder)
    size = {e["file"]: (folder / e["file"]).stat().st_size for e in entries}
    budget = 3 * max(size.values())
    planned = batches(folder, entries, budget)
    assert [e for b in planned for e in b] == entries and len(planned) >= 4
    for batch, following in itertools.pairwise(planned):
        total = sum(size[e["file"]] for e in batch)
        assert total <= budget < total + size[following[0]["file"]]
    with Client(served.url, served.key) as client:
        dataset = client.create_dataset("batched")
        sent: list[str] = []
        result = client.import_folder(dataset.id, folder, batch_bytes=budget,
                                      progress=lambda label, done, total: sent.append(label))
        assert (result.created, result.existing) == (12, 0)
        n = len(planned)
        assert list(dict.fromkeys(sent)) == [f"batch {k}/{n}" for k in range(1, n + 1)]
        assert client.import_folder(dataset.id, folder).existing == 12


@pytest.mark.parametrize(("labels", "message"), [
    (None, "No such file"),
    ("{not json", "not valid JSON"),
    ('{"file": "a.csv"}', "JSON array of objects"),
    ('[{"file": "../x.csv"}]', "must name a file"),
    ('[{"file": "missing.csv"}]', "no file 'missing.csv'"),
])
def test_a_folder_that_cannot_be_sent_is_named(tmp_path, labels, message):
    if labels is not None:
        (tmp_path / "labels.json").write_text(labels)
    with pytest.raises(FolderError, match=message):
        read_entries(tmp_path)


def test_download_is_checked_against_the_etag_and_leaves_no_partial_file(tmp_path):
    with Flaky([(200, b"not the bytes", {"ETag": '"' + "0" * 64 + '"'})] * 4) as flaky, \
            Client(flaky.url, "k", retries=1, backoff_s=0.01) as client:
        with pytest.raises(CorruptDownload, match="do not match the ETag"):
            client.download_bundle("m", 1, tmp_path / "m.zip")
    assert flaky.requests == 2 and list(tmp_path.iterdir()) == []


# -- retries ------------------------------------------------------------------------------
class Flaky:
    """A real HTTP server answering each request with the next (status, body, headers)."""

    def __init__(self, answers: list[tuple[int, bytes, dict]]) -> None:
        self.answers, self.requests = list(answers), 0
        owner = self

        class Handler(BaseHTTPRequestHandler):
            def _answer(self):
                length = int(self.headers.get("Content-Length") or 0)
                self.rfile.read(length)
                owner.requests += 1
                status, body, headers = owner.answers.pop(0)
                self.send_response(status)
                for k, v in {"Content-Length": str(len(body)), **headers}.items():
                    self.send_header(k, v)
                self.end_headers()
                self.wfile.write(body)

            do_GET = do_POST = do_PUT = _answer

            def log_message(self, *args):
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def __enter__(self) -> Flaky:
        return self

    def __exit__(self, *exc: object) -> None:
        self.server.shutdown()
        self.server.server_close()


UNAVAILABLE = (503, b'{"title": "Service unavailable", "status": 503, "detail": "busy"}',
               {"Content-Type": "application/problem+json"})
OK = (200, b"[]", {"Content-Type": "application/json"})
JOB = {"dataset_id": "d", "event": "snap"}


def test_a_get_is_retried_on_503_until_it_answers():
    with Flaky([UNAVAILABLE, UNAVAILABLE, OK]) as flaky, \
            Client(flaky.url, "k", retries=3, backoff_s=0.01) as client:
        assert client.datasets() == []
    assert flaky.requests == 3


def test_a_job_submission_is_never_retried_on_503():
    with Flaky([UNAVAILABLE, OK]) as flaky, \
            Client(flaky.url, "k", retries=3, backoff_s=0.01) as client:
        with pytest.raises(ApiError) as refused:
            client.submit_job("d", "snap")
        assert (refused.value.status, refused.value.detail) == (503, "busy")
    assert flaky.requests == 1


def test_a_429_is_retried_for_any_request_after_retry_after():
    limited = (429, b'{"title": "Too many requests", "status": 429, "detail": "slow down"}',
               {"Content-Type": "application/problem+json", "Retry-After": "0"})
    with Flaky([limited, limited, limited]) as flaky, \
            Client(flaky.url, "k", retries=2, backoff_s=0.01) as client:
        with pytest.raises(ApiError) as refused:
            client.submit_job("d", "snap")
        assert refused.value.status == 429
    assert flaky.requests == 3


def test_a_refused_connection_is_retried_then_raised():
    with Client(f"http://127.0.0.1:{free_port()}", "k", retries=2, backoff_s=0.01) as c:
        with pytest.raises(httpx.ConnectError):
            c.datasets()


# -- the key's sources ----------------------------------------------------------------------
def test_the_key_comes_from_the_file_then_the_environment_then_the_data_dir(tmp_path,
                                                                           monkeypatch):
    for name in ("TRANSIENT_API_KEY", "TRANSIENT_DATA_DIR"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.chdir(tmp_path)
    assert default_key() is None
    (tmp_path / "transient-data").mkdir()
    (tmp_path / "transient-data" / "api-key").write_text("from-data-dir\n")
    assert default_key() == "from-data-dir"
    monkeypatch.setenv("TRANSIENT_API_KEY", "from-env")
    assert default_key() == "from-env"
    (tmp_path / "key").write_text("from-file\n")
    assert default_key(tmp_path / "key") == "from-file"


# -- the ETA of a stage ---------------------------------------------------------------------
NOW = datetime(2026, 12, 16, 12, 0, tzinfo=UTC)


@pytest.mark.parametrize(("stage", "eta"), [
    ({"total": 10, "done": 0, "done_seconds": 0.0, "first_started": NOW}, None),
    ({"total": 10, "done": 3, "done_seconds": 6.0, "first_started": None}, None),
    ({"total": 10, "done": 10, "done_seconds": 20.0,
      "first_started": NOW - timedelta(seconds=10)}, 0.0),
    # 4 units of 1 s in 2 s of wall time: 2 at once; 6 left → 3 s
    ({"total": 10, "done": 4, "done_seconds": 4.0,
      "first_started": NOW - timedelta(seconds=2)}, 3.0),
    # one at a time (a unit took 5 s, 10 s since start): never less than 1 at once
    ({"total": 4, "done": 1, "done_seconds": 5.0,
      "first_started": NOW - timedelta(seconds=10)}, 15.0),
])
def test_eta_from_the_done_units(stage, eta):
    assert eta_seconds(stage, NOW) == eta


@pytest.fixture(scope="module")
def trained(served, tiny_snap, tmp_path_factory):
    """A quick job run to its end on the service: (every view polled, the folder)."""
    folder = write_folder(tiny_snap.recordings, tmp_path_factory.mktemp("trained") / "d")
    with Client(served.url, served.key) as client:
        dataset = client.create_dataset("trained")
        client.import_folder(dataset.id, folder)
        job = client.submit_job(dataset.id, "snap", profile="quick", model_name="tiny")
        views = []
        client.wait(job.id, poll_s=0.3, on_progress=views.append)
    return views, folder


def test_a_running_job_reports_its_eta(trained):
    views, _ = trained
    running = [v.progress for v in views if v.status == "running"]
    assert any(p.eta_s is not None and p.eta_s >= 0 for p in running), running
    assert all(p.eta_s is None for p in running if p.done == 0)
    assert views[-1].status == "succeeded" and views[-1].progress.eta_s is None
    print("eta_s seen:", sorted({p.eta_s for p in running if p.eta_s is not None})[:10])


def test_the_client_reads_what_the_openapi_document_says(served):
    doc = httpx.get(served.url + "/openapi.json").json()
    paths = {(m.upper(), p) for p, item in doc["paths"].items() for m in item}
    used = {("GET", "/v1/datasets"), ("POST", "/v1/datasets"),
            ("POST", "/v1/datasets/{dataset_id}/recordings"),
            ("POST", "/v1/datasets/{dataset_id}/import"), ("POST", "/v1/jobs"),
            ("GET", "/v1/jobs/{job_id}"), ("POST", "/v1/jobs/{job_id}/cancel"),
            ("GET", "/v1/jobs/{job_id}/results"), ("GET", "/v1/jobs/{job_id}/report"),
            ("GET", "/v1/models/{name}/versions"),
            ("GET", "/v1/models/{name}/versions/{version}/bundle"),
            ("POST", "/v1/webhooks/secret"), ("GET", "/v1/webhooks/deliveries")}
    assert used <= paths
    assert json.loads(json.dumps(doc["components"]["schemas"]["JobOut"]))["properties"][
        "notify_url"]


def test_models_aliases_bundles_and_detection(served, trained, tmp_path):
    views, folder = trained
    entry = read_entries(folder)[-1]
    with Client(served.url, served.key) as client:
        result = client.job_result(views[-1].id)
        assert result["model"] == {"name": "tiny", "version": 1}
        assert [m.name for m in client.models()] == ["tiny"]
        assert [v.version for v in client.versions("tiny")] == [1]
        assert client.set_alias("tiny", "production", 1).version == 1
        assert client.version("tiny", "production").aliases == ["production"]
        by_alias = client.download_bundle("tiny", "production", tmp_path / "a.zip")
        newest = client.download_bundle("tiny", None, tmp_path / "b.zip")
        assert by_alias.read_bytes() == newest.read_bytes()
        found = client.detect("tiny", 1, folder / entry["file"], events=entry["events"])
        assert found.samples > 0 and found.stream is not None
        with pytest.raises(ApiError) as unknown:
            client.download_bundle("tiny", "staging", tmp_path / "c.zip")
        assert unknown.value.status == 404 and not (tmp_path / "c.zip").exists()


def test_viewer_samples_and_suggestions(served, trained):
    views, _ = trained
    with Client(served.url, served.key) as client:
        recording = client.recordings(views[-1].dataset_id)[0]
        whole = client.recording_data(recording.id, max_points=100)
        assert (whole.mode, whole.stop, len(whole.values)) == (
            "minmax", recording.n_samples, len(recording.channels))
        part = client.recording_data(recording.id, start=10, stop=60,
                                     channels=recording.channels[:1])
        assert (part.mode, part.x[0], len(part.x), part.channels) == (
            "full", 10, 50, recording.channels[:1])
        found = client.suggestions(recording.id, "other", limit=3)
        assert found.label == "other" and 1 <= len(found.suggestions) <= 3


def test_keys_are_listed_created_and_revoked_through_the_client(served):
    with Client(served.url, served.key) as client:
        before = {k.prefix for k in client.list_keys()}
        made = client.create_key()
        assert made.key and made.key.startswith(f"tr_{made.prefix}_")
        assert {k.prefix for k in client.list_keys()} == before | {made.prefix}
        with Client(served.url, made.key) as other:
            assert other.datasets() is not None
            client.revoke_key(made.prefix)
            with pytest.raises(ApiError) as denied:
                other.datasets()
        assert denied.value.status == 401
        assert next(k for k in client.list_keys() if k.prefix == made.prefix).revoked_at
