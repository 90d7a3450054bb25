"""Jobs over HTTP on SQLite and PostgreSQL: submit, read, cancel, limits, a whole run.

No worker runs in the background here; where units must run, the test drives them itself
in-process with :class:`workers.runner.UnitRunner` (and :class:`workers.supervisor.Supervisor`
for the sweeps), exactly as a worker would.
"""

from __future__ import annotations

import io
import json
import re
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from api.db import Job, JobUnit
from core.preparation import PreparedData
from core.recordings import load_folder, write_folder
from core.search import JobSpec
from tests.api.helpers import counts, folder_zip

FOLDER = "tiny_snap"  # the folder's basename is the HTTP dataset's name as well


# -- helpers (test_job_lifecycle.py uses them too) -----------------------------------------
@pytest.fixture(scope="session")
def snap_folder(tiny_snap, tmp_path_factory) -> Path:
    """``tiny_snap`` (6 parts × 2 recordings, 3 channels) in the folder format."""
    return write_folder(tiny_snap.recordings, tmp_path_factory.mktemp("folders") / FOLDER)


def import_folder(client, auth, folder: Path, *, name: str | None = None,
                  mutate: Callable[[list], None] | None = None) -> str:
    """A new dataset named after the folder (or ``name``) holding the folder's recordings."""
    created = client.post("/v1/datasets", headers=auth, json={"name": name or folder.name})
    assert created.status_code == 201, created.text
    ds = created.json()["id"]
    imported = client.post(f"/v1/datasets/{ds}/import", headers=auth, files={
        "file": ("bulk.zip", io.BytesIO(folder_zip(folder, mutate)), "application/zip")})
    assert imported.status_code == 201, imported.text
    return ds


def submit(client, auth, dataset_id: str, **body):
    return client.post("/v1/jobs", headers=auth,
                       json={"dataset_id": dataset_id, "event": "snap", "profile": "quick",
                             **body})


def job_rows(app) -> tuple[int, int]:
    """(jobs rows, job_units rows)."""
    with app.state.engine.connect() as c:
        return (c.scalar(select(func.count()).select_from(Job)),
                c.scalar(select(func.count()).select_from(JobUnit)))


@contextmanager
def running_service(database_url: str, data_dir: Path, **settings) -> Iterator[tuple]:
    """Like the ``service`` fixture, with ``settings`` overrides: (app, client, a, b)."""
    from api.app import create_app
    from api.db import make_sessionmaker, transaction
    from api.db.migrate import upgrade
    from api.keys import create_workspace_with_key
    from api.settings import ServiceSettings

    upgrade(database_url)
    app = create_app(ServiceSettings(data_dir=data_dir, database_url=database_url,
                                     max_upload_bytes=2_000_000, **settings))
    with transaction(make_sessionmaker(app.state.engine)) as s:
        _, key_a = create_workspace_with_key(s, "alpha")
        _, key_b = create_workspace_with_key(s, "beta")
    client = TestClient(app)
    try:
        yield app, client, {"Authorization": f"Bearer {key_a}"}, \
            {"Authorization": f"Bearer {key_b}"}
    finally:
        client.close()
        app.state.engine.dispose()


@contextmanager
def unit_runner(settings) -> Iterator:
    from workers.runner import UnitRunner

    runner = UnitRunner(settings, name="test-worker")
    try:
        yield runner
    finally:
        runner.close()


@contextmanager
def supervisor(settings) -> Iterator:
    from workers.supervisor import Supervisor

    sup = Supervisor(settings)
    try:
        yield sup
    finally:
        sup.runner.close()


def is_problem(response, status: int) -> dict:
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith("application/problem+json")
    body = response.json()
    assert body["status"] == status and body["detail"]
    return body


# -- submit and read -----------------------------------------------------------------------
@pytest.mark.parametrize(("procedure", "first"), [("staged", "channels"), ("rnn", "rnn_grow")])
def test_a_submitted_job_runs_at_once_and_reads_back_by_its_location(service, snap_folder,
                                                                      procedure, first):
    app, client, auth, _ = service
    ds = import_folder(client, auth, snap_folder)
    response = submit(client, auth, ds, procedure=procedure, model_name="snap-A", seed=7)
    assert response.status_code == 202, response.text
    job = response.json()
    assert response.headers["location"] == f"/v1/jobs/{job['id']}"
    assert job["dataset_id"] == ds and job["model_name"] == "snap-A"
    assert job["status"] == "running"  # the workspace runs fewer than max_running_jobs
    assert job["spec"]["procedure"] == procedure and job["spec"]["seed"] == 7
    assert job["spec"]["profile"] == "quick" and job["spec"]["event"] == "snap"
    progress = job["progress"]
    assert progress["stage"] == first and progress["stage_number"] == 1
    assert progress["stages"] >= 2 and progress["total"] > 0 and progress["done"] == 0
    assert job["units"] == {"total": progress["total"], "done": 0, "failed": 0,
                            "redelivered": 0}
    assert job["timings"]["created_at"] and job["timings"]["started_at"]
    assert job["timings"]["finished_at"] is None and job["timings"]["cancelled_at"] is None
    assert job["error"] is None
    assert job["links"]["self"] == response.headers["location"]
    assert job["links"]["cancel"] == f"/v1/jobs/{job['id']}/cancel"

    got = client.get(response.headers["location"], headers=auth)
    assert got.status_code == 200 and got.json() == job
    listed = client.get("/v1/jobs", headers=auth)
    assert listed.status_code == 200 and [j["id"] for j in listed.json()] == [job["id"]]
    assert [j["id"] for j in client.get("/v1/jobs?status=running", headers=auth).json()] \
        == [job["id"]]
    assert client.get("/v1/jobs?status=queued", headers=auth).json() == []
    assert job_rows(app) == (1, progress["total"])


def test_model_name_defaults_to_the_event_label(service, snap_folder):
    _, client, auth, _ = service
    ds = import_folder(client, auth, snap_folder)
    response = submit(client, auth, ds)
    assert response.status_code == 202, response.text
    assert response.json()["model_name"] == "snap"


def _one_group(labels: list) -> None:
    for entry in labels:
        entry["group"] = "part01"


# (case, body change, or a word for a dataset made for the case, status, problem field)
BAD_SUBMISSIONS = [
    ("unknown dataset", {"dataset_id": "00000000-0000-4000-8000-000000000000"}, 404, None),
    ("other workspace's dataset", "other", 404, None),
    ("unknown event label", {"event": "slip"}, 422, "event"),
    ("unknown settings key", {"settings": {"no_such_setting": 1}}, 422, "settings"),
    ("invalid setting", {"settings": {"seeds": 0}}, 422, "settings"),
    ("unknown stage setting", {"stage_settings": {"n_maximum": 3}}, 422, "stage_settings"),
    ("invalid profile", {"profile": "fastest"}, 422, "profile"),
    ("invalid procedure", {"procedure": "deep"}, 422, "procedure"),
    ("negative seed", {"seed": -1}, 422, "seed"),
    ("no recordings", "empty", 422, "dataset_id"),
    ("one group only", "one group", 422, "dataset_id"),
    ("invalid stage setting", {"stage_settings": {"n_max": 0}}, 422, "stage_settings"),
    ("non-integer setting", {"settings": {"seeds": 1.5}}, 422, "settings"),
    ("negative arming time", {"settings": {"arming_s": -0.1}}, 422, "settings"),
    ("non-list grid", {"stage_settings": {"primal_P": 5}}, 422, "stage_settings"),
    ("string grid", {"stage_settings": {"primal_P": "abc"}}, 422, "stage_settings"),
    ("fractional n_max", {"stage_settings": {"n_max": 2.5}}, 422, "stage_settings"),
    ("settings key in stage settings", {"settings": {"stage": 1}}, 422, "settings"),
    ("baseline longer than recordings", {"settings": {"baseline_samples": 1000000}}, 422,
     "dataset_id"),
    ("extra top-level field", {"priority": "high"}, 422, "priority"),
    ("traversal model name", {"model_name": "../x"}, 422, "model_name"),
    ("blank model name", {"model_name": ""}, 422, "model_name"),
    ("no event", {"event": ""}, 422, "event"),
]


@pytest.mark.parametrize(("case", "change", "status", "field"),
                         [pytest.param(*b, id=b[0]) for b in BAD_SUBMISSIONS])
def test_bad_submissions_get_a_problem_and_change_nothing(service, snap_folder, case, change,
                                                          status, field):
    app, client, auth, auth_b = service
    ds = import_folder(client, auth, snap_folder)
    body = {"dataset_id": ds, "event": "snap", "profile": "quick"}
    if change == "other":
        body["dataset_id"] = import_folder(client, auth_b, snap_folder)
    elif change == "empty":
        body["dataset_id"] = client.post("/v1/datasets", headers=auth,
                                         json={"name": "empty"}).json()["id"]
    elif change == "one group":
        body["dataset_id"] = import_folder(client, auth, snap_folder, name="grouped",
                                           mutate=_one_group)
    else:
        body.update(change)
    before = job_rows(app), counts(app)
    problem = is_problem(client.post("/v1/jobs", headers=auth, json=body), status)
    if field is not None:
        assert problem["field"] == field, problem
    if case == "one group":
        assert "group" in problem["detail"], problem
    assert (job_rows(app), counts(app)) == before  # no rows, no stored blobs
    assert client.get("/v1/jobs", headers=auth).json() == []


def test_without_a_valid_key_jobs_answer_401(service, snap_folder):
    app, client, auth, _ = service
    ds = import_folder(client, auth, snap_folder)
    body = {"dataset_id": ds, "event": "snap", "profile": "quick"}
    is_problem(client.post("/v1/jobs", json=body), 401)
    is_problem(client.post("/v1/jobs", json=body,
                           headers={"Authorization": "Bearer tr_nope_nope"}), 401)
    is_problem(client.get("/v1/jobs"), 401)
    assert job_rows(app) == (0, 0)
    job = submit(client, auth, ds).json()
    for method, path in (("get", ""), ("post", "/cancel"), ("get", "/results"),
                         ("get", "/report")):
        is_problem(client.request(method, f"/v1/jobs/{job['id']}{path}"), 401)
    assert client.get(f"/v1/jobs/{job['id']}", headers=auth).json()["status"] == "running"


# -- isolation, outputs before success, cancel -----------------------------------------
def test_another_workspace_sees_no_trace_of_a_job(service, snap_folder):
    _, client, auth_a, auth_b = service
    job = submit(client, auth_a, import_folder(client, auth_a, snap_folder)).json()
    for method, path in (("get", ""), ("post", "/cancel"), ("get", "/results"),
                         ("get", "/report")):
        response = client.request(method, f"/v1/jobs/{job['id']}{path}", headers=auth_b)
        is_problem(response, 404)
    missing = client.get("/v1/jobs/00000000-0000-4000-8000-000000000000", headers=auth_b)
    assert missing.json()["detail"] == response.json()["detail"]  # exactly like a missing one
    assert client.get("/v1/jobs", headers=auth_b).json() == []
    # B's cancel attempt changed nothing
    assert client.get(f"/v1/jobs/{job['id']}", headers=auth_a).json()["status"] == "running"


def test_results_and_report_answer_409_until_the_job_has_succeeded(service, snap_folder):
    _, client, auth, _ = service
    job = submit(client, auth, import_folder(client, auth, snap_folder)).json()
    for what in ("results", "report"):
        problem = is_problem(client.get(f"/v1/jobs/{job['id']}/{what}", headers=auth), 409)
        assert "running" in problem["detail"]


def test_a_cancelled_job_stops_for_good(service, snap_folder):
    app, client, auth, _ = service
    job = submit(client, auth, import_folder(client, auth, snap_folder)).json()
    cancelled = client.post(f"/v1/jobs/{job['id']}/cancel", headers=auth)
    assert cancelled.status_code == 200, cancelled.text
    body = cancelled.json()
    assert body["status"] == "cancelled" and body["error"] is None
    assert body["timings"]["cancelled_at"] is not None
    assert body["timings"]["finished_at"] == body["timings"]["cancelled_at"]
    assert client.get(f"/v1/jobs/{job['id']}", headers=auth).json() == body
    again = is_problem(client.post(f"/v1/jobs/{job['id']}/cancel", headers=auth), 409)
    assert "cancelled" in again["detail"]
    for what in ("results", "report"):
        is_problem(client.get(f"/v1/jobs/{job['id']}/{what}", headers=auth), 409)
    with unit_runner(app.state.settings) as runner:
        assert runner.execute() is False  # nothing of the job can be claimed any more
        assert runner.units_run == 0
    assert client.get(f"/v1/jobs/{job['id']}", headers=auth).json()["units"]["done"] == 0


def test_jobs_beyond_the_workspace_limit_wait_queued(database_url, tmp_path, snap_folder):
    with running_service(database_url, tmp_path, max_running_jobs=1) as (app, client, a, b):
        ds_a, ds_b = import_folder(client, a, snap_folder), import_folder(client, b, snap_folder)
        first = submit(client, a, ds_a).json()
        second = submit(client, a, ds_a)
        assert second.status_code == 202, second.text
        second = second.json()
        other = submit(client, b, ds_b).json()
        assert (first["status"], second["status"], other["status"]) == (
            "running", "queued", "running")  # the limit is per workspace
        assert second["timings"]["started_at"] is None
        assert [j["id"] for j in client.get("/v1/jobs?status=queued", headers=a).json()] \
            == [second["id"]]
        with supervisor(app.state.settings) as sup:
            sup.tick()  # no room yet
            assert client.get(f"/v1/jobs/{second['id']}", headers=a).json()["status"] \
                == "queued"
            with unit_runner(app.state.settings) as runner:  # a queued job's units wait
                claim = runner.claim()
                assert claim is not None and claim.job_id == first["id"]
            assert client.post(f"/v1/jobs/{first['id']}/cancel",
                               headers=a).status_code == 200
            sup.tick()
        promoted = client.get(f"/v1/jobs/{second['id']}", headers=a).json()
        assert promoted["status"] == "running" and promoted["timings"]["started_at"]
        assert client.get(f"/v1/jobs/{other['id']}", headers=b).json()["status"] == "running"


# -- a whole job, in-process -----------------------------------------------------------
def _refuse(constant: str):
    raise AssertionError(f"the result holds {constant}, which is not JSON")


def test_a_quick_job_runs_to_success_with_the_local_executors_result(service, snap_folder):
    from workers.local import LocalExecutor

    app, client, auth, _ = service
    ds = import_folder(client, auth, snap_folder)
    job = submit(client, auth, ds).json()
    with unit_runner(app.state.settings) as runner, supervisor(app.state.settings) as sup:
        for _ in range(3):  # the runner reduces each stage itself; ticks are a safety net
            while runner.execute():
                pass
            sup.tick()
            if client.get(f"/v1/jobs/{job['id']}", headers=auth).json()["status"] != \
                    "running":
                break
    done = client.get(f"/v1/jobs/{job['id']}", headers=auth).json()
    assert done["status"] == "succeeded", done
    assert done["error"] is None
    assert done["progress"]["stage"] == "final"
    assert done["progress"]["stage_number"] == done["progress"]["stages"]
    assert done["progress"]["done"] == done["progress"]["total"] == 1
    assert done["units"]["failed"] == 0 and done["units"]["redelivered"] == 0
    assert done["units"]["done"] == done["units"]["total"] == runner.units_run
    assert done["timings"]["finished_at"] >= done["timings"]["started_at"]
    is_problem(client.post(f"/v1/jobs/{job['id']}/cancel", headers=auth), 409)

    results = client.get(f"/v1/jobs/{job['id']}/results", headers=auth)
    assert results.status_code == 200
    assert results.headers["content-type"].startswith("application/json")
    result = json.loads(results.text, parse_constant=_refuse)  # strict JSON: no NaN
    assert {"stages", "selected", "timings", "spec"} <= set(result)
    assert result["spec"] == done["spec"]
    assert set(result["timings"]["stages_s"]) == {
        "channels", "npost", "npre", "svm_coarse", "svm_refine", "final"}
    assert result["timings"]["total_s"] >= 0
    report = client.get(f"/v1/jobs/{job['id']}/report", headers=auth)
    assert report.status_code == 200
    assert report.headers["content-type"].startswith("text/html")
    assert "<html" in report.text.lower()

    # the same search on the same folder with the local executor gives the same result
    spec = JobSpec.create("snap", profile="quick")
    data = PreparedData.build(load_folder(snap_folder), spec.event, spec.settings, spec.seed)
    expected, _, _ = LocalExecutor(1).run(spec, data)
    del result["timings"]
    assert result.pop("model") == {"name": "snap", "version": 1}  # the registration
    assert json.dumps(result, sort_keys=True) == json.dumps(expected, sort_keys=True)


def test_the_default_model_name_is_a_safe_name_made_from_the_event_label():
    from api.jobs.schemas import MODEL_NAME
    from api.jobs.service import default_model_name

    for label, name in (("snap", "snap"), ("../snap motion", "snap-motion"), ("///", "model"),
                        ("x" * 300, "x" * 100)):
        assert default_model_name(label) == name
        assert re.fullmatch(MODEL_NAME, name)
