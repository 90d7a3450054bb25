"""The operating point over HTTP (SPEC §3, §5): a job with a false-alarm budget ships a
threshold that meets it on validation, and ``…/threshold`` makes a new version whose bundle
replays on the same data as the job's threshold curve says."""

from __future__ import annotations

import pytest

from api.client import ApiError, Client
from core.bundle import read_bundle
from core.evaluation import stream_replay, summarise_replay
from core.operating_point import choose_threshold
from core.recordings import load_folder
from tests.api.test_jobs import import_folder, running_service, submit, unit_runner

LOW = -1e3  # a configured threshold below every score: false alarms on validation
POINT = ("hits", "misses", "false_alarms", "delay_ms_median")


@pytest.fixture(scope="module")
def budgeted(migrated_url, tmp_path_factory, tiny_snap):
    """A quick job with ``max_false_alarms_per_hour`` 0 and a low default threshold."""
    from core.recordings import write_folder

    folder = write_folder(tiny_snap.recordings, tmp_path_factory.mktemp("f") / "tiny_snap")
    with running_service(migrated_url, tmp_path_factory.mktemp("data")) as (app, client, a, b):
        job = submit(client, a, import_folder(client, a, folder),
                     settings={"decision_threshold": LOW, "max_false_alarms_per_hour": 0.0})
        assert job.status_code == 202, job.text
        with unit_runner(app.state.settings) as runner:
            while runner.execute():
                pass
        job = client.get(f"/v1/jobs/{job.json()['id']}", headers=a).json()
        assert job["status"] == "succeeded", job
        result = client.get(f"/v1/jobs/{job['id']}/results", headers=a).json()
        yield client, a, b, result, folder


def _point(curve: list[dict], threshold: float) -> dict:
    return next(p for p in curve if p["threshold"] == threshold)


def _replay(bundle: bytes, folder, groups: list[str], manifest_key: str = "replay") -> dict:
    detector, manifest = read_bundle(bundle)
    recordings = [r for r in load_folder(folder).recordings if r.group in groups]
    replay = manifest[manifest_key]
    outcomes = stream_replay(detector, recordings, replay["label"],
                             tolerance=replay["tolerance"], max_delay=replay["max_delay"])
    return summarise_replay(outcomes, detector.sample_rate_hz)


def test_the_budget_picks_a_threshold_that_meets_it_on_validation(budgeted):
    _, _, _, result, _ = budgeted
    selected = result["selected"]
    curve = selected["threshold_curve"]
    assert _point(curve, LOW)["false_alarms"] > 0  # the default would raise false alarms
    chosen = _point(curve, selected["decision_threshold"])
    assert chosen == choose_threshold(curve, 0.0)
    assert chosen["false_alarms_per_hour"] == 0.0 and chosen["hits"] > 0
    stream = selected["validation"]["stream"]
    assert {k: stream[k] for k in POINT} == {k: chosen[k] for k in POINT}


def test_a_new_threshold_makes_a_version_whose_bundle_replays_as_the_curve_says(budgeted):
    client, a, _, result, folder = budgeted
    curve = result["selected"]["threshold_curve"]
    # another point: the most hits of the curve, false alarms allowed
    other = max(curve, key=lambda p: (p["hits"], -p["false_alarms"]))
    made = client.post("/v1/models/snap/versions/1/threshold", headers=a,
                       json={"threshold": other["threshold"]})
    assert made.status_code == 201, made.text
    version = made.json()
    v1 = client.get("/v1/models/snap/versions/1", headers=a).json()
    assert version["version"] == 2 and version["job_id"] == v1["job_id"]
    selected = version["selected"]
    assert selected["parent_version"] == 1 and selected["decision_threshold"] == other[
        "threshold"]
    assert selected["params"] == v1["selected"]["params"]
    assert {k: selected["validation"]["stream"][k] for k in POINT} == {
        k: other[k] for k in POINT}
    assert (selected["test"] is None) == (v1["selected"]["test"] is None)
    bundle = client.get("/v1/models/snap/versions/2/bundle", headers=a).content
    detector, manifest = read_bundle(bundle)
    parent, _ = read_bundle(client.get("/v1/models/snap/versions/1/bundle", headers=a).content)
    assert manifest["parent_version"] == 1 and manifest["model"]["version"] == 2
    assert manifest["decision_threshold"] == manifest["trigger"]["threshold"] == other[
        "threshold"]
    for name, value in parent.params.items():
        assert (detector.params[name] == value).all()
    replayed = _replay(bundle, folder, result["split"]["validation"])
    assert {k: replayed[k] for k in POINT} == {k: other[k] for k in POINT}


def test_a_budget_through_the_client_and_what_is_refused(budgeted):
    client, a, b, result, _ = budgeted
    curve = result["selected"]["threshold_curve"]
    api = Client("http://testserver", a["Authorization"].split()[1],
                 transport=client._transport, retries=0)
    made = api.rethreshold("snap", 1, max_false_alarms_per_hour=0.0)
    assert made.selected["decision_threshold"] == choose_threshold(curve, 0.0)["threshold"]
    assert made.selected["parent_version"] == 1 and made.version > 1
    for body in ({}, {"threshold": 0.1, "max_false_alarms_per_hour": 1.0},
                 {"max_false_alarms_per_hour": -1.0}, {"threshold": "x"}, {"limit": 1}):
        refused = client.post("/v1/models/snap/versions/1/threshold", headers=a, json=body)
        assert refused.status_code == 422, (body, refused.text)
        assert refused.headers["content-type"].startswith("application/problem+json")
    other = client.post("/v1/models/snap/versions/1/threshold", headers=b,
                        json={"threshold": 0.0})
    assert other.status_code == 404
    with pytest.raises(ApiError):
        api.rethreshold("snap", 99, threshold=0.0)


@pytest.mark.parametrize("budget", [-1.0, "2", True])
def test_a_job_with_a_bad_budget_is_refused_naming_the_field(budgeted, budget):
    client, a, _, result, _ = budgeted
    jobs = len(client.get("/v1/jobs", headers=a).json())
    refused = submit(client, a, result["spec"].get("dataset_id") or _dataset_of(client, a),
                     settings={"max_false_alarms_per_hour": budget})
    assert refused.status_code == 422, refused.text
    assert "max_false_alarms_per_hour" in refused.text
    assert len(client.get("/v1/jobs", headers=a).json()) == jobs


def _dataset_of(client, auth) -> str:
    return client.get("/v1/datasets", headers=auth).json()[0]["id"]


def test_the_web_jobs_form_passes_the_budget_through(budgeted):
    """Runs last: it signs the shared client in."""
    from tests.api.test_web import signed_in

    client, a, _, _, _ = budgeted
    token = signed_in(client, a)
    dataset = _dataset_of(client, a)
    form = {"dataset_id": dataset, "event": "snap", "profile": "quick", "procedure": "staged",
            "max_false_alarms_per_hour": "0.5", "csrf_token": token}
    made = client.post("/jobs", data=form, follow_redirects=False)
    assert made.status_code == 303, made.text
    newest = client.get("/v1/jobs", headers=a).json()
    budgets = [j["spec"]["settings"]["max_false_alarms_per_hour"] for j in newest]
    assert 0.5 in budgets
    refused = client.post("/jobs", data={**form, "max_false_alarms_per_hour": "-1"})
    assert refused.status_code == 422 and "max_false_alarms_per_hour" in refused.text
