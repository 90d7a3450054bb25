"""Observability: ``/metrics`` (Prometheus text), request ids, structured JSON logs.

Through the ``service`` fixture (the app on real SQLite and PostgreSQL databases, units
run in-process by a real :class:`workers.runner.UnitRunner`), and a real ``transient
serve`` process whose stderr must be JSON lines only and which stops cleanly on SIGTERM.
"""

from __future__ import annotations

import io
import json
import logging
import re
import uuid
from collections.abc import Iterator
from contextlib import contextmanager

import httpx
from prometheus_client.parser import text_string_to_metric_families

from api.observability.logs import JsonFormatter, TextFormatter, bound
from tests.api.helpers import free_port, start, stop
from tests.api.test_jobs import (
    import_folder,
    snap_folder,  # noqa: F401 (a fixture)
    submit,
    unit_runner,
)

GENERATED = re.compile(r"[0-9a-f]{32}")


def scrape(client) -> dict[str, list]:
    """``/metrics`` parsed: {family name: [samples]}, checking the content type."""
    answer = client.get("/metrics")
    assert answer.status_code == 200, answer.text
    assert answer.headers["content-type"].startswith("text/plain; version=0.0.4")
    return {family.name: (family.type, family.samples)
            for family in text_string_to_metric_families(answer.text)}


def value(families: dict, name: str, sample: str | None = None, **labels: str) -> float:
    """The one sample ``sample`` (default: ``name``) of family ``name`` with ``labels``."""
    _, samples = families[name]
    found = [s.value for s in samples if s.name == (sample or name)
             and all(s.labels.get(k) == v for k, v in labels.items())]
    assert len(found) == 1, (name, sample, labels, samples)
    return found[0]


@contextmanager
def captured(*loggers: str, level: int = logging.DEBUG) -> Iterator[io.StringIO]:
    """Lines of ``loggers`` at ``level`` and above, formatted by the JSON formatter."""
    buffer = io.StringIO()
    handler = logging.StreamHandler(buffer)
    handler.setFormatter(JsonFormatter())
    saved = []
    for name in loggers:
        logger = logging.getLogger(name)
        saved.append((logger, logger.level))
        logger.setLevel(level)
        logger.addHandler(handler)
    try:
        yield buffer
    finally:
        for logger, old in saved:
            logger.removeHandler(handler)
            logger.setLevel(old)


def json_lines(buffer: io.StringIO) -> list[dict]:
    return [json.loads(line) for line in buffer.getvalue().splitlines() if line.strip()]


# -- /metrics --------------------------------------------------------------------------
def test_metrics_count_requests_by_route_template_and_read_jobs_and_units_from_the_db(
        service, snap_folder):  # noqa: F811
    app, client, auth, _ = service
    ds = import_folder(client, auth, snap_folder)
    for _ in range(2):
        assert client.get(f"/v1/datasets/{ds}", headers=auth).status_code == 200
    missing = str(uuid.uuid4())
    assert client.get(f"/v1/datasets/{missing}", headers=auth).status_code == 404
    assert client.get(f"/no/such/{missing}").status_code == 404
    answer = submit(client, auth, ds)
    assert answer.status_code == 202, answer.text
    job = answer.json()
    total = job["progress"]["total"]
    with unit_runner(app.state.settings) as runner:
        assert runner.execute() and runner.execute()

    families = scrape(client)
    kind, samples = families["transient_http_requests"]
    assert kind == "counter"
    counted = {(s.labels["method"], s.labels["route"], s.labels["status"]): s.value
               for s in samples if s.name == "transient_http_requests_total"}
    assert counted[("GET", "/v1/datasets/{dataset_id}", "200")] == 2
    assert counted[("GET", "/v1/datasets/{dataset_id}", "404")] == 1
    assert counted[("GET", "unmatched", "404")] == 1
    assert counted[("POST", "/v1/datasets/{dataset_id}/import", "201")] == 1
    assert counted[("POST", "/v1/jobs", "202")] == 1
    # route labels are templates of real routes: no id ever appears in a label
    templates = set(app.openapi()["paths"]) | {"unmatched"}
    assert {route for _, route, _ in counted} <= templates
    text = client.get("/metrics").text
    assert ds not in text and missing not in text and job["id"] not in text

    kind, samples = families["transient_http_request_duration_seconds"]
    assert kind == "histogram"
    labels = {"method": "GET", "route": "/v1/datasets/{dataset_id}"}
    assert value(families, "transient_http_request_duration_seconds",
                 "transient_http_request_duration_seconds_count", **labels) == 3
    assert value(families, "transient_http_request_duration_seconds",
                 "transient_http_request_duration_seconds_bucket", le="+Inf", **labels) == 3
    assert value(families, "transient_http_request_duration_seconds",
                 "transient_http_request_duration_seconds_sum", **labels) > 0

    # from the database, at scrape time: one running job, two units done by the runner
    assert value(families, "transient_database_up") == 1
    assert families["transient_jobs"][0] == "gauge"
    assert value(families, "transient_jobs", status="running") == 1
    assert all(value(families, "transient_jobs", status=s) == 0
               for s in ("queued", "succeeded", "failed", "cancelled"))
    assert value(families, "transient_units", status="done") == 2
    assert value(families, "transient_units", status="pending") == total - 2
    assert value(families, "transient_units", status="running") == 0
    assert value(families, "transient_queue_depth") == total - 2
    assert families["transient_unit_seconds"][0] == "summary"
    assert value(families, "transient_unit_seconds", "transient_unit_seconds_count") == 2
    assert value(families, "transient_unit_seconds", "transient_unit_seconds_sum") > 0
    assert "transient_broker_queue_messages" not in families  # no broker


def test_metrics_show_the_broker_queue_length_when_the_broker_answers(service):
    from fastapi.testclient import TestClient

    from api.app import create_app

    app, *_ = service
    for answers, shown in ((7, True), (None, False)):
        other = create_app(app.state.settings, queue_length=lambda a=answers: a)
        with TestClient(other) as client:
            families = scrape(client)
        other.state.engine.dispose()
        assert ("transient_broker_queue_messages" in families) is shown
        if shown:
            assert value(families, "transient_broker_queue_messages") == 7


# -- request ids and logs --------------------------------------------------------------
def test_a_sane_request_id_is_echoed_and_any_other_is_replaced(service):
    _, client, _, _ = service
    for given in ("abc.DEF_1-2", "x" * 64):
        answer = client.get("/healthz", headers={"X-Request-ID": given})
        assert answer.headers["x-request-id"] == given
    seen = set()
    for given in (None, "x" * 65, "with space", "semi;colon", "", "a/b"):
        headers = {} if given is None else {"X-Request-ID": given}
        answer = client.get("/v1/datasets", headers=headers)  # a 401 problem carries it too
        assert answer.status_code == 401
        assert GENERATED.fullmatch(answer.headers["x-request-id"]), answer.headers
        seen.add(answer.headers["x-request-id"])
    assert len(seen) == 6  # a new id per request


def test_the_access_log_is_one_json_line_per_request_with_its_request_id(service):
    _, client, auth, _ = service
    with captured("transient.access", level=logging.INFO) as lines:
        client.get("/v1/datasets/nope", headers={**auth, "X-Request-ID": "req-42"})
        client.get("/healthz")
    first, second = json_lines(lines)
    assert first["request_id"] == "req-42" and first["logger"] == "transient.access"
    assert (first["method"], first["route"], first["status"]) == (
        "GET", "/v1/datasets/{dataset_id}", 404)
    assert first["path"] == "/v1/datasets/nope" and first["duration_ms"] > 0
    assert first["message"].startswith("GET /v1/datasets/{dataset_id} 404 ")
    assert first["level"] == "INFO" and first["time"].endswith("Z")
    assert GENERATED.fullmatch(second["request_id"]) and second["route"] == "/healthz"
    assert "job_id" not in first and "unit_id" not in first  # only ids that are known


def test_a_units_log_lines_carry_its_job_and_unit_ids(service, snap_folder):  # noqa: F811
    app, client, auth, _ = service
    job_id = submit(client, auth, import_folder(client, auth, snap_folder)).json()["id"]
    with captured("transient.worker") as lines, unit_runner(app.state.settings) as runner:
        assert runner.execute()
    (line,) = [x for x in json_lines(lines) if " done in " in x["message"]]
    assert line["job_id"] == job_id and line["unit_id"] and "request_id" not in line
    assert line["level"] == "DEBUG" and line["logger"] == "transient.worker"


def test_the_formatters_show_the_bound_ids_and_the_traceback():
    record = logging.LogRecord("transient.test", logging.ERROR, __file__, 1, "boom %s",
                               ("now",), None)
    try:
        raise ValueError("bad")
    except ValueError:
        import sys

        record.exc_info = sys.exc_info()
    with bound(job_id="J", unit_id="U"):
        as_json = json.loads(JsonFormatter().format(record))
        as_text = TextFormatter().format(record)
    assert (as_json["message"], as_json["job_id"], as_json["unit_id"]) == ("boom now", "J", "U")
    assert "ValueError: bad" in as_json["exc_info"] and "request_id" not in as_json
    head = as_text.splitlines()[0]
    assert head.endswith("boom now [job_id=J unit_id=U]") and "ValueError: bad" in as_text


def test_transient_serve_writes_json_lines_only_and_stops_on_sigterm(tmp_path):
    port = free_port()
    process = start(tmp_path / "data", port)
    try:
        base = f"http://127.0.0.1:{port}"
        assert httpx.get(f"{base}/healthz", headers={"X-Request-ID": "probe-1"}).headers[
            "x-request-id"] == "probe-1"
        assert "transient_jobs" in httpx.get(f"{base}/metrics").text
    finally:
        err = stop(process)  # SIGTERM; killed (and failing below) after 20 s
    assert process.returncode == 0, err[-2000:]
    lines = [json.loads(line) for line in err.splitlines() if line.strip()]  # JSON only
    messages = [line["message"] for line in lines]
    assert any("its API key is in" in m and "api-key" in m for m in messages)
    assert any(m.startswith("serving on http://127.0.0.1:") for m in messages)
    (probe,) = [line for line in lines if line.get("request_id") == "probe-1"]
    assert (probe["route"], probe["status"]) == ("/healthz", 200)
    assert any(m.startswith("stopped the supervisor and the local pool") for m in messages)


def test_metrics_want_the_token_when_one_is_set(tmp_path):
    from fastapi.testclient import TestClient

    from api.app import create_app
    from api.db.migrate import upgrade
    from api.settings import ServiceSettings

    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    upgrade(url)
    token = "m" * 32
    app = create_app(ServiceSettings(data_dir=tmp_path, database_url=url, metrics_token=token))
    with TestClient(app) as client:
        for header in (None, "Bearer wrong", f"Basic {token}", f"Bearer {token}x"):
            refused = client.get("/metrics", headers={"Authorization": header} if header
                                 else {})
            assert refused.status_code == 401
            assert refused.headers["content-type"].startswith("application/problem+json")
        assert client.get("/metrics", headers={"Authorization": f"Bearer {token}"}
                          ).status_code == 200
    app.state.engine.dispose()


def test_the_database_series_are_a_snapshot_refreshed_after_its_window(sessions):
    from api.db import Dataset, Job, Workspace, transaction
    from api.observability.metrics import DatabaseCollector

    now = [0.0]
    collector = DatabaseCollector(sessions, snapshot_s=5.0, clock=lambda: now[0])

    def queued() -> float:
        family = next(f for f in collector.collect() if f.name == "transient_jobs")
        return next(s.value for s in family.samples if s.labels["status"] == "queued")

    before = queued()
    with transaction(sessions) as s:
        ws = Workspace(name=f"metrics-{uuid.uuid4().hex[:8]}")
        s.add(ws)
        s.flush()
        dataset = Dataset(workspace_id=ws.id, name="d")
        s.add(dataset)
        s.flush()
        s.add(Job(workspace_id=ws.id, dataset_id=dataset.id, model_name="m", spec={},
                  stage="channels", stage_count=6, prepared_sha256="0" * 64,
                  samples_sha256="0" * 64, recordings=[]))
    now[0] = 4.9
    assert queued() == before  # answered from the snapshot: no query
    now[0] = 5.0
    assert queued() == before + 1
