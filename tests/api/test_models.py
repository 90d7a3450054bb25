"""The model registry over HTTP on SQLite and PostgreSQL: a succeeded job's version with
its lineage, aliases, byte-identical bundle downloads with ETag, server-side detection,
and version numbers that never collide when jobs finish at the same moment."""

from __future__ import annotations

import hashlib
import json
import threading

import pytest
from sqlalchemy import select

from api.db import Job, Model, Recording, make_sessionmaker, transaction
from api.jobs.prepared import PreparedCache
from api.jobs.service import final_record
from api.models.registry import register_version
from core.bundle import read_bundle
from core.detection import detect_recording
from core.recordings import load_recording
from tests.api.helpers import counts
from tests.api.test_jobs import import_folder, running_service, submit, unit_runner


@pytest.fixture(scope="module")
def registered(migrated_url, tmp_path_factory, tiny_snap):
    """A service whose workspace A ran one quick job to success (model ``snap``, v1)."""
    from core.recordings import write_folder

    folder = write_folder(tiny_snap.recordings, tmp_path_factory.mktemp("f") / "tiny_snap")
    with running_service(migrated_url, tmp_path_factory.mktemp("data")) as (app, client, a, b):
        job = submit(client, a, import_folder(client, a, folder)).json()
        with unit_runner(app.state.settings) as runner:
            while runner.execute():
                pass
        assert client.get(f"/v1/jobs/{job['id']}", headers=a).json()["status"] == "succeeded"
        yield app, client, a, b, job, folder


def test_a_succeeded_job_registers_version_1_with_its_lineage(registered):
    app, client, a, _, job, _ = registered
    result = client.get(f"/v1/jobs/{job['id']}/results", headers=a).json()
    assert result["model"] == {"name": "snap", "version": 1}
    models = client.get("/v1/models", headers=a).json()
    assert [(m["name"], m["latest_version"]) for m in models] == [("snap", 1)]
    (version,) = client.get("/v1/models/snap/versions", headers=a).json()
    assert version == client.get("/v1/models/snap/versions/1", headers=a).json()
    assert version["job_id"] == job["id"] and version["kind"] == result["selected"]["kind"]
    assert version["selected"] == result["selected"]
    lineage = version["lineage"]
    with app.state.engine.connect() as c:
        shas = sorted(c.scalars(select(Recording.sha256).where(
            Recording.dataset_id == job["dataset_id"])))
    assert lineage["recordings"] == shas and len(shas) == 12
    assert lineage["dataset_id"] == job["dataset_id"] and lineage["job_id"] == job["id"]
    assert lineage["config"] == result["spec"] and lineage["package_version"]


def test_the_bundle_downloads_byte_identical_with_its_sha256_as_etag(registered):
    _, client, a, _, _, _ = registered
    first = client.get("/v1/models/snap/versions/1/bundle", headers=a)
    assert first.status_code == 200 and first.headers["content-type"] == "application/zip"
    sha = hashlib.sha256(first.content).hexdigest()
    assert first.headers["etag"] == f'"{sha}"'
    assert 'filename="snap-v1.zip"' in first.headers["content-disposition"]
    again = client.get("/v1/models/snap/versions/1/bundle", headers=a)
    assert again.content == first.content
    cached = client.get("/v1/models/snap/versions/1/bundle",
                        headers={**a, "If-None-Match": f'"{sha}"'})
    assert cached.status_code == 304 and cached.content == b""
    assert cached.headers["etag"] == f'"{sha}"'
    stale = client.get("/v1/models/snap/versions/1/bundle",
                       headers={**a, "If-None-Match": '"0000"'})
    assert stale.status_code == 200
    _, manifest = read_bundle(first.content)
    assert manifest["model"] == {"name": "snap", "version": 1}
    assert manifest["latency"]["push_p99_us"] > 0
    assert manifest["provenance"]["recordings"] == client.get(
        "/v1/models/snap/versions/1", headers=a).json()["lineage"]["recordings"]


def test_another_workspace_sees_no_model(registered):
    _, client, _, b, _, _ = registered
    assert client.get("/v1/models", headers=b).json() == []
    for path in ("/v1/models/snap/versions", "/v1/models/snap/versions/1",
                 "/v1/models/snap/versions/1/bundle"):
        answer = client.get(path, headers=b)
        assert answer.status_code == 404, path
    assert client.put("/v1/models/snap/aliases/production", headers=b,
                      json={"version": 1}).status_code == 404


def test_an_alias_names_a_version_everywhere_a_number_does(registered):
    _, client, a, _, _, _ = registered
    put = client.put("/v1/models/snap/aliases/production", headers=a, json={"version": 1})
    assert put.status_code == 200 and put.json()["version"] == 1
    assert client.get("/v1/models/snap/versions/production", headers=a).json()["version"] == 1
    by_alias = client.get("/v1/models/snap/versions/production/bundle", headers=a)
    by_number = client.get("/v1/models/snap/versions/1/bundle", headers=a)
    assert by_alias.headers["etag"] == by_number.headers["etag"]
    assert client.get("/v1/models", headers=a).json()[0]["aliases"] == {"production": 1}
    assert client.put("/v1/models/snap/aliases/production", headers=a,
                      json={"version": 9}).status_code == 404
    assert client.put("/v1/models/snap/aliases/../x", headers=a,
                      json={"version": 1}).status_code in (404, 422)
    assert client.put("/v1/models/snap/aliases/9lives", headers=a,
                      json={"version": 1}).status_code == 422
    assert client.get("/v1/models/snap/versions/staging", headers=a).status_code == 404


def test_detect_on_the_server_equals_the_bundle_alone(registered):
    app, client, a, _, _, folder = registered
    labels = json.loads((folder / "labels.json").read_text())
    entry = labels[0]
    path = folder / entry["file"]
    before = counts(app)
    answer = client.post("/v1/models/snap/versions/1/detect", headers=a, files={
        "file": (entry["file"], path.read_bytes(), "text/csv")},
        data={"events": json.dumps(entry["events"])})
    assert answer.status_code == 200, answer.text
    found = answer.json()
    bundle = client.get("/v1/models/snap/versions/1/bundle", headers=a).content
    detector, manifest = read_bundle(bundle)
    recording = load_recording(path, file=entry["file"], group="g", events=entry["events"],
                               sample_rate_hz=detector.sample_rate_hz)
    offline = detect_recording(detector, manifest, recording)
    assert found["detections"] == offline["detections"] and found["detections"]
    assert found["stream"] == offline["stream"] and found["stream"]["hits"] == 1
    assert counts(app) == before  # nothing stored
    bad = client.post("/v1/models/snap/versions/1/detect", headers=a,
                      files={"file": ("x.csv", b"not,a\nrecording", "text/csv")})
    assert bad.status_code == 422 and counts(app) == before


def test_a_recording_of_the_models_channels_alone_is_enough(registered, tmp_path):
    """POST …/detect and `transient detect` take a CSV holding only the channels the model
    reads (in any order), and report what they report on the full recording."""
    import subprocess

    import numpy as np

    from tests.api.helpers import TRANSIENT

    app, client, a, _, _, folder = registered
    entry = json.loads((folder / "labels.json").read_text())[0]
    bundle = client.get("/v1/models/snap/versions/1/bundle", headers=a).content
    detector, _ = read_bundle(bundle)
    full = load_recording(folder / entry["file"], file=entry["file"], group="g", events=[],
                          sample_rate_hz=detector.sample_rate_hz)
    own = list(reversed(detector.channels))
    assert len(own) < len(full.channels)  # the dataset has channels the model ignores
    columns = np.column_stack([full.data[:, full.channels.index(c)] for c in own])
    narrow = tmp_path / "narrow.csv"
    np.savetxt(narrow, columns, delimiter=",", header=",".join(own), comments="", fmt="%.17g")
    events = {"events": json.dumps(entry["events"])}
    before = counts(app)
    expected = client.post("/v1/models/snap/versions/1/detect", headers=a, data=events, files={
        "file": (entry["file"], (folder / entry["file"]).read_bytes(), "text/csv")}).json()
    answer = client.post("/v1/models/snap/versions/1/detect", headers=a, data=events, files={
        "file": ("narrow.csv", narrow.read_bytes(), "text/csv")})
    assert answer.status_code == 200, answer.text
    found = answer.json()
    assert found["detections"] == expected["detections"] and found["detections"]
    assert found["stream"] == expected["stream"] and counts(app) == before
    (tmp_path / "snap.zip").write_bytes(bundle)
    done = subprocess.run([TRANSIENT, "detect", str(tmp_path / "snap.zip"), str(narrow),
                           "--events", events["events"], "--json"],
                          capture_output=True, text=True, check=True)
    assert json.loads(done.stdout)["detections"] == expected["detections"]
    others = [c for c in full.channels if c not in own]  # every channel but the model's
    lacking = tmp_path / "lacking.csv"
    np.savetxt(lacking, full.data[:, [full.channels.index(c) for c in others]],
               delimiter=",", header=",".join(others), comments="")
    missing = client.post("/v1/models/snap/versions/1/detect", headers=a, files={
        "file": ("lacking.csv", lacking.read_bytes(), "text/csv")})
    assert missing.status_code == 422 and own[0] in missing.json()["detail"]
    assert counts(app) == before


def test_jobs_finishing_at_the_same_moment_get_distinct_versions(registered):
    app, _, _, _, job, _ = registered
    sessions = make_sessionmaker(app.state.engine)
    store = app.state.store
    with transaction(sessions) as s:
        done = s.get(Job, job["id"])
        final = final_record(s, done)
        with store.open(done.result_sha256) as handle:
            result = json.load(handle)
        twins = []
        for _ in range(6):
            twin = Job(**{c.name: getattr(done, c.name) for c in Job.__table__.columns
                          if c.name != "id"})
            s.add(twin)
            s.flush()
            twins.append(twin.id)
    data = PreparedCache(store).get(done.prepared_sha256)
    barrier = threading.Barrier(len(twins))
    numbers: list[int] = []

    def finish(job_id: str) -> None:
        barrier.wait()
        with transaction(sessions) as s:
            row = register_version(s, store, s.get(Job, job_id), result, final, data, {})
            numbers.append(row.version)

    threads = [threading.Thread(target=finish, args=(j,)) for j in twins]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(numbers) == list(range(2, 2 + len(twins)))
    with transaction(sessions) as s:
        assert s.scalar(select(Model.latest_version).where(Model.name == "snap")) == 7



def test_a_fresh_environment_with_numpy_alone_detects_what_the_server_does(registered,
                                                                            tmp_path):
    """The bundle in a new venv with only numpy and onnxruntime (examples/fresh_venv_check.py):
    the same detections as the server's detect route, ONNX scores within 1e-5."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
    from fresh_venv_check import make_venv, run

    _, client, a, _, _, folder = registered
    bundle = tmp_path / "snap-v1.zip"
    bundle.write_bytes(client.get("/v1/models/snap/versions/1/bundle", headers=a).content)
    entry = json.loads((folder / "labels.json").read_text())[-1]
    server = client.post("/v1/models/snap/versions/1/detect", headers=a, files={
        "file": (entry["file"], (folder / entry["file"]).read_bytes(), "text/csv")}).json()
    fresh = run(bundle, folder / entry["file"], make_venv(tmp_path / "venv"))
    assert fresh["detections"] == server["detections"] and fresh["detections"]
    assert fresh["test_vectors"] > 0 and fresh["onnx_max_abs_diff"] <= 1e-5
    heavy = {"scipy", "sklearn", "torch", "cvxpy", "pyarrow", "matplotlib", "fastapi",
             "sqlalchemy", "celery", "api", "workers"}
    assert not heavy & set(fresh["modules"]), fresh["modules"]  # none is even installed


def test_transient_detect_offline_reports_what_the_server_does(registered, tmp_path):
    import subprocess

    from tests.api.helpers import TRANSIENT

    _, client, a, _, _, folder = registered
    bundle = tmp_path / "snap-v1.zip"
    bundle.write_bytes(client.get("/v1/models/snap/versions/1/bundle", headers=a).content)
    entry = json.loads((folder / "labels.json").read_text())[1]
    server = client.post("/v1/models/snap/versions/1/detect", headers=a, files={
        "file": (entry["file"], (folder / entry["file"]).read_bytes(), "text/csv")},
        data={"events": json.dumps(entry["events"])}).json()
    # the events come from the labels.json beside the file
    done = subprocess.run([TRANSIENT, "detect", str(bundle), str(folder / entry["file"]),
                           "--json"], capture_output=True, text=True, check=True)
    offline = json.loads(done.stdout)
    assert offline == server
    text = subprocess.run([TRANSIENT, "detect", str(bundle), str(folder / entry["file"])],
                          capture_output=True, text=True, check=True).stdout
    assert f"{len(server['detections'])} detection(s)" in text and "1 hit" in text
    missing = subprocess.run([TRANSIENT, "detect", str(tmp_path / "none.zip"),
                              str(folder / entry["file"])], capture_output=True, text=True)
    assert missing.returncode == 2 and "none.zip" in missing.stderr


def test_evaluate_replays_a_version_as_the_job_did_on_its_test_groups(registered):
    from api.client import ApiError, Client
    from core.detection import evaluate_bundle, select_groups
    from core.recordings import load_folder

    app, client, a, _, job, folder = registered
    result = client.get(f"/v1/jobs/{job['id']}/results", headers=a).json()
    test_groups = result["split"]["test"]
    assert test_groups
    before = counts(app)
    body = {"dataset_id": job["dataset_id"], "groups": test_groups}
    answer = client.post("/v1/models/snap/versions/1/evaluate", headers=a, json=body)
    assert answer.status_code == 200, answer.text
    evaluated = answer.json()
    assert evaluated["totals"] == result["selected"]["test"]["stream"]
    assert {r["group"] for r in evaluated["recordings"]} == set(test_groups)
    assert evaluated["model"] == "snap" and evaluated["version"] == 1
    detector, manifest = read_bundle(
        client.get("/v1/models/snap/versions/1/bundle", headers=a).content)
    offline = evaluate_bundle(detector, manifest,
                              select_groups(load_folder(folder).recordings, test_groups))
    assert evaluated["totals"] == offline["totals"]
    assert [{k: v for k, v in r.items() if k != "name"} for r in evaluated["recordings"]] == \
        [{k: v for k, v in r.items() if k != "name"} for r in offline["recordings"]]
    everything = client.post("/v1/models/snap/versions/1/evaluate", headers=a,
                             json={"dataset_id": job["dataset_id"]}).json()
    assert everything["totals"]["recordings"] == 12
    with Client("http://testserver", a["Authorization"].split()[1],
                transport=client._transport, retries=0) as c:
        assert c.evaluate("snap", 1, job["dataset_id"], groups=test_groups).model_dump(
            mode="json") == evaluated
        with pytest.raises(ApiError) as info:
            c.evaluate("snap", 1, job["dataset_id"], groups=["nowhere"])
        assert info.value.status == 422 and info.value.field == "groups"
    assert counts(app) == before  # nothing stored


def test_evaluate_is_scoped_to_the_workspace_and_bounded(registered):
    from tests.api.test_jobs import import_folder

    app, client, a, b, job, folder = registered
    url = "/v1/models/snap/versions/1/evaluate"
    own = {"dataset_id": job["dataset_id"]}
    assert client.post(url, headers=b, json=own).status_code == 404  # A's model
    theirs = import_folder(client, b, folder, name="b-eval")
    answer = client.post(url, headers=a, json={"dataset_id": theirs})
    assert answer.status_code == 404 and "dataset" in answer.json()["detail"]
    assert client.delete(f"/v1/datasets/{theirs}", headers=b).status_code == 204
    for bad, field in (({**own, "groups": []}, "groups"), ({**own, "extra": 1}, "extra"),
                       ({}, "dataset_id")):
        answer = client.post(url, headers=a, json=bad)
        assert answer.status_code == 422 and field in answer.text, bad
    settings = app.state.settings
    app.state.settings = settings.model_copy(update={"max_evaluate_samples": 100})
    try:
        answer = client.post(url, headers=a, json=own)
    finally:
        app.state.settings = settings
    assert answer.status_code == 413
    assert "TRANSIENT_MAX_EVALUATE_SAMPLES" in answer.json()["detail"]


def test_lifecycle_deletes_through_the_client(registered, tmp_path):
    """Runs last (it deletes v1): versions pinned by an alias, jobs that made a version or
    still run, and datasets a queued job uses answer 409; then each goes, others' are 404,
    and the sweeper frees what no row refers to any more."""
    import zipfile

    from api.client import ApiError, Client
    from api.datasets.service import referenced_blobs

    app, client, a, b, job, _ = registered
    dataset_id = job["dataset_id"]
    with transaction(make_sessionmaker(app.state.engine)) as s:  # a finished job, no version
        done = s.get(Job, job["id"])
        twin = Job(**{c.name: getattr(done, c.name) for c in Job.__table__.columns
                      if c.name != "id"})
        s.add(twin)
        s.flush()
        twin_id = twin.id

    def session_client(auth):
        return Client("http://testserver", auth["Authorization"].split()[1],
                      transport=client._transport, retries=0)

    def refused(call, *args) -> ApiError:
        with pytest.raises(ApiError) as info:
            call(*args)
        return info.value

    with session_client(a) as c, session_client(b) as other:
        c.set_alias("snap", "production", 1)
        pinned = refused(c.delete_version, "snap", 1)
        assert pinned.status == 409 and "production" in pinned.detail
        made = refused(c.delete_job, job["id"])
        assert made.status == 409 and "version 1 of model 'snap'" in made.detail
        assert refused(other.delete_alias, "snap", "production").status == 404
        assert refused(other.delete_version, "snap", 1).status == 404
        c.delete_alias("snap", "production")
        assert refused(c.delete_alias, "snap", "production").status == 404
        c.delete_version("snap", 1)
        assert refused(c.version, "snap", 1).status == 404
        assert 1 not in [v.version for v in c.versions("snap")]
        assert refused(other.delete_job, job["id"]).status == 404
        c.delete_job(job["id"])
        assert refused(c.job, job["id"]).status == 404

        queued = c.submit_job(dataset_id, "snap", profile="quick", model_name="other")
        busy = refused(c.delete_dataset, dataset_id)
        assert busy.status == 409 and queued.id in busy.detail
        running = refused(c.delete_job, queued.id)
        assert running.status == 409 and "only a finished job" in running.detail
        c.cancel_job(queued.id)
        c.delete_job(queued.id)

        out = c.export_dataset(dataset_id, tmp_path / "export.zip")
        with zipfile.ZipFile(out) as z:
            assert len(json.loads(z.read("labels.json"))) == 12
        shas = [r.sha256 for r in c.recordings(dataset_id)]
        assert refused(other.delete_dataset, dataset_id).status == 404
        c.delete_dataset(dataset_id)
        assert refused(c.dataset, dataset_id).status == 404
        # the other versions' jobs stay, without their dataset
        assert c.job(twin_id).dataset_id is None
        assert all(j.dataset_id is None for j in c.jobs())
        c.delete_job(twin_id)

    with transaction(make_sessionmaker(app.state.engine)) as s:
        keep = referenced_blobs(s)
    removed = app.state.store.sweep(keep, older_than_s=-1)
    assert set(shas) <= set(removed)
    assert not any(app.state.store.path_of(sha).exists() for sha in shas)
