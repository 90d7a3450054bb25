"""Bounds on what a request, key or workspace controls (api/limits.py): each refused at
once with a problem naming the limit, nothing stored; and JSON the service must not take
(non-finite numbers, integers beyond 64 bits, deep nesting, non-ASCII digits) is a 4xx."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from sqlalchemy import func, select

from api.db import Job, JobUnit
from api.limits import RateLimiter
from api.strict_json import strict_json
from tests.api.helpers import counts, csv_bytes, upload
from tests.api.test_jobs import import_folder, is_problem, running_service, snap_folder, submit

__all__ = ["snap_folder"]  # a fixture of test_jobs, used here too


def _dataset(client, auth, name: str = "d", **body) -> str:
    created = client.post("/v1/datasets", headers=auth, json={"name": name, **body})
    assert created.status_code == 201, created.text
    return created.json()["id"]


def _wide_csv(columns: int, rows: int = 50) -> bytes:
    header = "t," + ",".join(f"c{k}" for k in range(columns))
    line = ",".join(["0.5"] * columns)
    return (header + "\n" + "\n".join(f"{r / 250:.3f},{line}" for r in range(rows))
            + "\n").encode()


def _npz(columns: int) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, data=np.zeros((100, columns)))
    return buffer.getvalue()


@pytest.fixture
def small(tmp_path):
    """A service on SQLite with small limits."""
    with running_service(f"sqlite:///{tmp_path / 'db.sqlite'}", tmp_path,
                         max_channels=8, max_events_per_recording=3,
                         max_units_per_job=1000) as served:
        yield served


# -- channels and events -----------------------------------------------------------------
def test_channels_beyond_the_limit_are_refused_at_creation_and_first_upload(small):
    app, client, a, _ = small
    too_many = client.post("/v1/datasets", headers=a,
                           json={"name": "wide", "channels": [f"c{k}" for k in range(9)]})
    body = is_problem(too_many, 422)
    assert body["field"] == "channels" and body["limit"] == "max_channels"
    ds = _dataset(client, a)
    before = counts(app)
    for name, content in (("wide.csv", _wide_csv(5000)), ("wide.npz", _npz(9))):
        refused = upload(client, a, ds, content, name=name)
        body = is_problem(refused, 422)
        assert body["field"] == "channels" and "TRANSIENT_MAX_CHANNELS" in body["detail"]
    assert counts(app) == before
    assert client.get(f"/v1/datasets/{ds}", headers=a).json()["channels"] is None
    assert upload(client, a, ds, _wide_csv(8), name="ok.csv",
                  events="[]").status_code == 201


def test_events_beyond_the_limit_are_refused_on_upload_and_patch(small):
    app, client, a, _ = small
    ds = _dataset(client, a)
    four = json.dumps([{"label": "snap", "index": 10 * k} for k in range(1, 5)])
    before = counts(app)
    body = is_problem(upload(client, a, ds, csv_bytes(), events=four), 422)
    assert body["field"] == "events" and body["limit"] == "max_events_per_recording"
    assert counts(app) == before
    rec = upload(client, a, ds, csv_bytes()).json()
    patched = client.patch(f"/v1/recordings/{rec['id']}", headers=a,
                           json={"events": json.loads(four)})
    assert is_problem(patched, 422)["field"] == "events"
    assert client.get(f"/v1/recordings/{rec['id']}", headers=a).json()["events"] == [
        {"label": "snap", "index": 120}]


def test_an_import_with_a_recording_over_the_event_limit_stores_nothing(small, snap_folder):
    app, client, a, _ = small
    ds = _dataset(client, a)

    def crowd(labels):
        labels[0]["events"] = [{"label": "snap", "index": 5 * k} for k in range(1, 5)]

    from tests.api.helpers import folder_zip

    before = counts(app)
    refused = client.post(f"/v1/datasets/{ds}/import", headers=a, files={
        "file": ("bulk.zip", io.BytesIO(folder_zip(snap_folder, crowd)), "application/zip")})
    assert is_problem(refused, 422)["limit"] == "max_events_per_recording"
    assert counts(app) == before


# -- jobs --------------------------------------------------------------------------------
def _job_rows(app) -> tuple[int, int]:
    with app.state.engine.connect() as c:
        return (c.scalar(select(func.count()).select_from(Job)),
                c.scalar(select(func.count()).select_from(JobUnit)))


def test_units_are_counted_from_the_spec_and_refused_before_anything_is_built(small):
    app, client, a, _ = small
    ds = _dataset(client, a, channels=[f"c{k}" for k in range(8)])
    refused = client.post("/v1/jobs", headers=a, json={
        "dataset_id": ds, "event": "snap", "profile": "standard",
        "stage_settings": {"max_channels": 8}})
    body = is_problem(refused, 422)
    assert body["limit"] == "max_units_per_job" and body["field"] == "stage_settings"
    assert body["units"] > app.state.settings.max_units_per_job
    assert _job_rows(app) == (0, 0)


@pytest.mark.parametrize(("change", "named"), [
    ({"settings": {"seeds": 1_000_000_000}}, "seeds"),
    ({"settings": {"seeds": 1e9}}, "seeds"),
    ({"settings": {"mining_iterations": 100_000}}, "mining_iterations"),
    ({"stage_settings": {"primal_P": [1.0 + k for k in range(1000)],
                         "dual_P": [1.0 + k for k in range(1000)],
                         "dual_l": [1.0 + k for k in range(1000)]}}, "grids"),
    ({"stage_settings": {"n_max": 100_000}}, "n_max"),
    ({"stage_settings": {"refine_points": 1000}}, "refine_points"),
])
def test_settings_beyond_their_range_answer_422_naming_them(small, change, named):
    app, client, a, _ = small
    ds = _dataset(client, a, channels=["Fz", "Tx", "Ty"])
    refused = client.post("/v1/jobs", headers=a, json={"dataset_id": ds, "event": "snap",
                                                       "profile": "quick", **change})
    assert named in is_problem(refused, 422)["detail"]
    assert _job_rows(app) == (0, 0)


def test_unfinished_jobs_beyond_the_workspace_limit_answer_429(database_url, tmp_path,
                                                               snap_folder):
    with running_service(database_url, tmp_path, max_queued_jobs=2,
                         queue_retry_after_s=7) as (app, client, a, b):
        ds_a, ds_b = import_folder(client, a, snap_folder), import_folder(client, b, snap_folder)
        assert [submit(client, a, ds_a).status_code for _ in range(2)] == [202, 202]
        refused = submit(client, a, ds_a)
        body = is_problem(refused, 429)
        assert refused.headers["Retry-After"] == "7" and body["limit"] == "max_queued_jobs"
        assert _job_rows(app)[0] == 2
        assert submit(client, b, ds_b).status_code == 202  # per workspace
        first = client.get("/v1/jobs", headers=a).json()[-1]
        assert client.post(f"/v1/jobs/{first['id']}/cancel", headers=a).status_code == 200
        assert submit(client, a, ds_a).status_code == 202  # an ended job frees a place


# -- storage -----------------------------------------------------------------------------
def test_stored_bytes_beyond_the_workspace_quota_answer_413(database_url, tmp_path):
    one = len(csv_bytes())
    with running_service(database_url, tmp_path,
                         max_workspace_bytes=3 * one) as (app, client, a, b):
        ds = _dataset(client, a)
        assert upload(client, a, ds, csv_bytes(seed=1)).status_code == 201
        before = counts(app)
        refused = upload(client, a, ds, csv_bytes(seed=2))
        body = is_problem(refused, 413)
        assert body["limit"] == "max_workspace_bytes" and body["quota"] == 3 * one
        assert "TRANSIENT_MAX_WORKSPACE_BYTES" in body["detail"]
        assert counts(app) == before
        other = _dataset(client, b)
        assert upload(client, b, other, csv_bytes(seed=2)).status_code == 201


# -- request rate ------------------------------------------------------------------------
def test_requests_beyond_a_keys_rate_answer_429_and_other_keys_go_on(tmp_path):
    with running_service(f"sqlite:///{tmp_path / 'db.sqlite'}", tmp_path,
                         rate_limit_per_s=0.01, rate_limit_burst=3) as (_, client, a, b):
        assert [client.get("/v1/datasets", headers=a).status_code for _ in range(3)] == [
            200] * 3
        refused = client.get("/v1/datasets", headers=a)
        body = is_problem(refused, 429)
        assert int(refused.headers["Retry-After"]) >= 1 and body["limit"] == "rate_limit_per_s"
        assert client.get("/v1/datasets", headers=b).status_code == 200
        assert client.get("/healthz").status_code == 200  # unauthenticated routes: no bucket


def test_the_token_bucket_refills_at_its_rate():
    now = [0.0]
    bucket = RateLimiter(2.0, 2, clock=lambda: now[0])
    assert [bucket.take("k") for _ in range(2)] == [0.0, 0.0]
    assert bucket.take("k") == pytest.approx(0.5)
    now[0] = 0.5
    assert bucket.take("k") == 0.0
    assert bucket.take("other") == 0.0
    assert RateLimiter(0, 1).take("k") == 0.0  # rate 0: no limit


# -- JSON the service does not take --------------------------------------------------------
@pytest.mark.parametrize("raw", [
    '{"name": "x", "sample_rate_hz": NaN}',
    '{"name": "x", "sample_rate_hz": Infinity}',
    '{"name": "x", "sample_rate_hz": -Infinity}',
    '{"name": "x", "sample_rate_hz": 1e999}',
    '{"name": "x", "sample_rate_hz": 18446744073709551616}',
    '{"name": "x", "extra": ' + "[" * 100_000 + "]" * 100_000 + "}",
    '{"name": "x", "extra": ' + "[" * 40 + "]" * 40 + "}",
])
def test_non_finite_huge_and_deep_json_is_a_4xx_and_stores_nothing(small, raw):
    _, client, a, _ = small
    for content_type in ("application/json", None):
        headers = {**a, **({"Content-Type": content_type} if content_type else {})}
        refused = client.post("/v1/datasets", headers=headers, content=raw)
        assert 400 <= refused.status_code < 500, refused.text
        assert refused.headers["content-type"].startswith("application/problem+json")
    assert client.get("/v1/datasets", headers=a).json() == []


def test_a_json_body_over_the_cap_is_413_with_or_without_a_key(small):
    """The JSON check reads the body before any route: the body cap met there is its own
    413 problem, not a 500 (it once escaped the middleware as an exception)."""
    _, client, a, _ = small
    raw = ('{"name": "x", "extra": "' + "x" * (2 << 20) + '"}').encode()

    def chunked():  # no Content-Length: the cap is met while reading
        for start in range(0, len(raw), 1 << 16):
            yield raw[start:start + (1 << 16)]

    for headers in (a, {}):
        refused = client.post("/v1/datasets", headers={**headers, "Content-Type":
                                                      "application/json"}, content=chunked())
        assert refused.status_code == 413, refused.text
        assert refused.headers["content-type"].startswith("application/problem+json")
        assert "larger than" in refused.json()["detail"]
    assert client.get("/v1/datasets", headers=a).json() == []


def test_non_finite_numbers_in_a_job_or_an_event_are_refused(small):
    _, client, a, _ = small
    ds = _dataset(client, a, channels=["Fz", "Tx", "Ty"])
    start = '{"dataset_id": "' + ds + '", "event": "snap", '
    for raw in (start + '"settings": {"cost_fp": NaN}}',
                start + '"stage_settings": {"p1": Infinity}}'):
        assert is_problem(client.post("/v1/jobs", headers={
            **a, "Content-Type": "application/json"}, content=raw), 422)["field"] == "body"
    rec_ds = _dataset(client, a, "recordings")
    rec = upload(client, a, rec_ds, csv_bytes()).json()
    for t in ("1e308", "Infinity", "1e999"):
        patched = client.patch(f"/v1/recordings/{rec['id']}", headers={
            **a, "Content-Type": "application/json"},
            content='{"events": [{"label": "snap", "t": ' + t + '}]}')
        assert patched.status_code == 422, patched.text


@pytest.mark.parametrize("rate", [5e-324, 0.0, 1e300])
def test_a_dataset_rate_outside_the_range_is_refused(small, rate):
    _, client, a, _ = small
    refused = client.post("/v1/datasets", headers=a, json={"name": "r", "sample_rate_hz": rate})
    assert is_problem(refused, 422)["field"] == "sample_rate_hz"


@pytest.mark.parametrize("version", ["²", "١", "𝟙", str(2**63), str(2**31), "9" * 400])
def test_versions_with_non_ascii_or_huge_digits_are_404(small, version):
    _, client, a, _ = small
    answer = client.get(f"/v1/models/m/versions/{version}", headers=a)
    assert answer.status_code == 404 and answer.headers["content-type"].startswith(
        "application/problem+json")


def test_an_alias_version_beyond_the_stored_integers_is_422(small):
    _, client, a, _ = small
    for version in (2**31, 2**63, 2**64):
        answer = client.put("/v1/models/m/aliases/production", headers=a,
                            json={"version": version})
        assert 400 <= answer.status_code < 500 and answer.status_code != 404, answer.text


def test_strict_json_keeps_what_json_allows():
    assert strict_json('{"a": [1, -2.5e3, 9223372036854775807, null, "NaN"]}') == {
        "a": [1, -2500.0, 2**63 - 1, None, "NaN"]}


# -- fair claims -------------------------------------------------------------------------
def test_claims_go_round_robin_across_workspaces(database_url, tmp_path, snap_folder):
    from tests.api.test_jobs import unit_runner

    with running_service(database_url, tmp_path, max_running_jobs=5) as (app, client, a, b):
        ds_a, ds_b = import_folder(client, a, snap_folder), import_folder(client, b, snap_folder)
        # A floods first: three jobs, all older than B's one
        a_jobs = {submit(client, a, ds_a).json()["id"] for _ in range(3)}
        b_job = submit(client, b, ds_b).json()["id"]
        with unit_runner(app.state.settings) as runner:
            claimed = [runner.claim().job_id for _ in range(6)]
        owners = ["a" if job in a_jobs else "b" for job in claimed]
        assert owners == ["a", "b", "a", "b", "a", "b"], owners
        assert {j for j in claimed if j not in a_jobs} == {b_job}
        # within a workspace its oldest running job comes first
        assert len({j for j in claimed if j in a_jobs}) == 1


# -- cancel stops running units ------------------------------------------------------------
def test_a_cancel_stops_the_running_unit_and_frees_its_worker(tmp_path, snap_folder):
    import threading

    from tests.api.test_jobs import unit_runner

    with running_service(f"sqlite:///{tmp_path / 'db.sqlite'}", tmp_path) as (
            app, client, a, _):
        ds = import_folder(client, a, snap_folder)
        # one unit of this job runs for minutes: 100 seeds × 100 mining iterations
        job = submit(client, a, ds, settings={"seeds": 100, "mining_iterations": 100,
                                              "background_per_recording": 200}).json()
        with unit_runner(app.state.settings) as runner:
            started = threading.Event()
            claim_of = runner.claim

            def claim(unit_id=None):
                found = claim_of(unit_id)
                started.set()
                return found

            runner.claim = claim
            worker = threading.Thread(target=runner.execute)
            worker.start()
            started.wait()
            assert client.post(f"/v1/jobs/{job['id']}/cancel", headers=a).status_code == 200
            worker.join()
            assert (runner.units_stopped, runner.units_run) == (1, 0)
        with app.state.engine.connect() as c:
            statuses = set(c.scalars(select(JobUnit.status).where(JobUnit.job_id == job["id"])))
        assert statuses == {"pending"}  # handed back, never recorded; the job is cancelled
