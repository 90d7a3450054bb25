"""Datasets and recordings over HTTP on SQLite and PostgreSQL (one parametrised fixture)."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from api.db import make_sessionmaker, transaction
from tests.api.helpers import HEADER, counts, csv_bytes, upload


def test_upload_list_get_relabel_delete_and_idempotent_reupload(service):
    app, client, auth, _ = service
    created = client.post("/v1/datasets", headers=auth, json={"name": "snap"})
    assert created.status_code == 201
    ds = created.json()["id"]
    first = upload(client, auth, ds, csv_bytes())
    assert first.status_code == 201, first.text
    rec = first.json()
    assert rec["channels"] == ["Fx", "Fy", "Fz"] and rec["n_samples"] == 200
    assert rec["sample_rate_hz"] == 250.0 and rec["events"] == [{"label": "snap", "index": 120}]
    again = upload(client, auth, ds, csv_bytes())
    assert again.status_code == 200 and again.json()["id"] == rec["id"]
    assert counts(app) == (1, 2)  # one row; the raw CSV and its normalised array
    assert client.get(f"/v1/datasets/{ds}", headers=auth).json()["channels"] == ["Fx", "Fy", "Fz"]
    listed = client.get(f"/v1/datasets/{ds}/recordings", headers=auth).json()
    assert [r["id"] for r in listed] == [rec["id"]]
    patched = client.patch(f"/v1/recordings/{rec['id']}", headers=auth,
                           json={"group": "part09", "events": [{"label": "snap", "t": 0.2},
                                                               {"label": "slide", "index": 10}]})
    assert patched.status_code == 200, patched.text
    assert patched.json()["group"] == "part09"
    assert patched.json()["events"] == [{"label": "slide", "index": 10},
                                        {"label": "snap", "index": 50}]
    out_of_range = client.patch(f"/v1/recordings/{rec['id']}", headers=auth,
                                json={"events": [{"label": "snap", "index": 500}]})
    assert out_of_range.status_code == 422 and out_of_range.json()["field"] == "events[0].index"
    assert client.delete(f"/v1/recordings/{rec['id']}", headers=auth).status_code == 204
    assert client.get(f"/v1/recordings/{rec['id']}", headers=auth).status_code == 404


def npz_with_pickle() -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, data=np.array([object()] * 4, dtype=object))
    return buffer.getvalue()


BAD = [  # (case, body, file name, extra fields, status, where)
    ("nan cell", HEADER.encode() + b"0,1,2,3\n0.004,nan,2,3\n0.008,1,2,3\n", "a.csv", {}, 422,
     {"row": 2, "column": "Fx"}),
    ("ragged row", HEADER.encode() + b"0,1,2,3\n0.004,1,2\n0.008,1,2,3\n", "a.csv", {}, 422,
     {"row": 2}),
    ("non-numeric cell", HEADER.encode() + b"0,1,2,3\n0.004,1,x,3\n0.008,1,2,3\n", "a.csv", {},
     422, {"row": 2, "column": "Fy"}),
    ("non-uniform time",
     HEADER.encode() + b"0,1,2,3\n0.004,1,2,3\n0.008,1,2,3\n0.012,1,2,3\n0.030,1,2,3\n",
     "a.csv", {}, 422, {"row": 5}),
    ("duplicate channels", b"t,Fx,Fx,Fz\n0,1,2,3\n0.004,1,2,3\n", "a.csv", {}, 422,
     {"column": "Fx"}),
    ("empty file", b"", "a.csv", {}, 422, {}),
    ("event out of range", None, "a.csv", {"events": '[{"label": "snap", "index": 9999}]'},
     422, {}),
    ("events not json", None, "a.csv", {"events": "[{"}, 422, {"field": "events"}),
    ("no group", None, "a.csv", {"group": ""}, 422, {"field": "group"}),
    ("group too long", None, "a.csv", {"group": "g" * 201}, 422, {"field": "group"}),
    ("wrong channels", b"t,Fx,Fy,Tz\n0,1,2,3\n0.004,1,2,3\n0.008,1,2,3\n", "a.csv", {}, 422,
     {"field": "channels"}),
    ("unsupported type", b"hello", "notes.txt", {}, 415, {}),
    ("pickled npz", npz_with_pickle(), "a.npz", {}, 422, {}),
    ("parquet garbage", b"PAR1 not really", "a.parquet", {}, 422, {}),
    ("over the size cap", b"0" * 2_500_000, "a.csv", {}, 413, {}),
]


@pytest.mark.parametrize(("case", "body", "name", "extra", "status", "where"), BAD,
                         ids=[b[0] for b in BAD])
def test_bad_input_gets_a_problem_and_changes_nothing(service, case, body, name, extra, status,
                                                      where):
    app, client, auth, _ = service
    ds = client.post("/v1/datasets", headers=auth, json={"name": "d"}).json()["id"]
    assert upload(client, auth, ds, csv_bytes(seed=1)).status_code == 201  # sets Fx, Fy, Fz
    before = counts(app)
    fields = {"group": "part02", "events": '[{"label": "snap", "index": 1}]', **extra}
    response = upload(client, auth, ds, csv_bytes(seed=2) if body is None else body, name=name,
                      group=fields.pop("group"), events=fields.pop("events"), extra=fields)
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith("application/problem+json")
    problem = response.json()
    assert problem["status"] == status and problem["detail"]
    for key, value in where.items():
        assert problem.get(key) == value, problem
    assert counts(app) == before
    assert not any(app.state.store.tmp_dir.iterdir())


def test_unknown_and_revoked_keys_get_the_same_401(service):
    app, client, auth, _ = service
    from api.keys import revoke_key

    missing = client.get("/v1/datasets")
    unknown = client.get("/v1/datasets", headers={"Authorization": "Bearer tr_nope_nope"})
    key = auth["Authorization"].split()[1]
    with transaction(make_sessionmaker(app.state.engine)) as s:
        assert revoke_key(s, key.split("_")[1])
    revoked = client.get("/v1/datasets", headers=auth)
    assert missing.status_code == unknown.status_code == revoked.status_code == 401
    assert unknown.content == revoked.content == missing.content


def test_another_workspaces_objects_answer_404_like_nonexistent_ones(service):
    _, client, auth, other = service
    ds = client.post("/v1/datasets", headers=auth, json={"name": "mine"}).json()["id"]
    rec = upload(client, auth, ds, csv_bytes()).json()["id"]
    ghost = "00000000-0000-0000-0000-000000000000"
    routes = [("get", "/v1/datasets/{d}"), ("get", "/v1/datasets/{d}/recordings"),
              ("get", "/v1/recordings/{r}"), ("delete", "/v1/recordings/{r}"),
              ("patch", "/v1/recordings/{r}")]
    for method, route in routes:
        kwargs = {"json": {"group": "x"}} if method == "patch" else {}
        theirs = getattr(client, method)(route.format(d=ds, r=rec), headers=other, **kwargs)
        nobody = getattr(client, method)(route.format(d=ghost, r=ghost), headers=other,
                                         **kwargs)
        assert theirs.status_code == nobody.status_code == 404, route
        assert theirs.json()["title"] == nobody.json()["title"]
        assert theirs.content == nobody.content  # byte for byte: nothing leaks
    foreign = upload(client, other, ds, csv_bytes(seed=5))
    assert foreign.status_code == 404
    foreign_import = client.post(f"/v1/datasets/{ds}/import", headers=other,
                                 files={"file": ("a.zip", io.BytesIO(b"PK"), "application/zip")})
    assert foreign_import.status_code == 404
    assert foreign.content == foreign_import.content
    assert client.get("/v1/datasets", headers=other).json() == []
    # and the owner still sees everything intact
    assert client.get(f"/v1/recordings/{rec}", headers=auth).status_code == 200


def test_openapi_documents_every_route(service):
    _, client, _, _ = service
    spec = client.get("/openapi.json").json()
    for path in ("/v1/datasets", "/v1/datasets/{dataset_id}/recordings",
                 "/v1/recordings/{recording_id}", "/healthz", "/readyz"):
        assert path in spec["paths"]
    assert client.get("/docs").status_code == 200
    assert client.get("/healthz").json() == {"status": "ok"}
    assert client.get("/readyz").json() == {"status": "ready"}
    assert json.dumps(spec)  # serialisable


def test_the_plot_is_a_png_of_the_channels_and_is_workspace_scoped(service):
    _, client, auth, other = service
    ds = client.post("/v1/datasets", headers=auth, json={"name": "p"}).json()["id"]
    rec = upload(client, auth, ds, csv_bytes()).json()["id"]
    plot = client.get(f"/v1/recordings/{rec}/plot", headers=auth)
    assert plot.status_code == 200 and plot.headers["content-type"] == "image/png"
    assert plot.content.startswith(b"\x89PNG\r\n\x1a\n") and len(plot.content) > 5_000
    assert client.get(f"/v1/recordings/{rec}/plot", headers=other).status_code == 404
    # cached by content: the same bytes again; new events give a new plot
    assert client.get(f"/v1/recordings/{rec}/plot", headers=auth).content == plot.content
    patched = client.patch(f"/v1/recordings/{rec}", headers=auth,
                           json={"events": [{"label": "snap", "index": 3}]})
    assert patched.status_code == 200, patched.text
    again = client.get(f"/v1/recordings/{rec}/plot", headers=auth)
    assert again.status_code == 200 and again.content != plot.content


def test_too_many_multipart_parts_are_refused_before_anything_is_stored(service):
    app, client, auth, _ = service
    ds = client.post("/v1/datasets", headers=auth, json={"name": "m"}).json()["id"]
    before = counts(app)
    fields = {f"f{k}": "x" for k in range(50)}
    response = upload(client, auth, ds, csv_bytes(), extra=fields)
    assert response.status_code == 413, response.text
    assert response.headers["content-type"].startswith("application/problem+json")
    malformed = client.post(f"/v1/datasets/{ds}/recordings", headers={
        **auth, "Content-Type": "multipart/form-data"}, content=b"--x\r\n")
    assert malformed.status_code == 400
    not_multipart = client.post(f"/v1/datasets/{ds}/recordings", headers={
        **auth, "Content-Type": "application/json"}, content=b"{}")
    assert not_multipart.status_code == 415
    assert counts(app) == before and not any(app.state.store.tmp_dir.iterdir())
