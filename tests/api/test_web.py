"""The web app's sessions, CSRF and all-or-nothing dataset import, over HTTP on SQLite and
PostgreSQL (the browser tests in tests/web drive the same pages in Chromium)."""

from __future__ import annotations

import io
import re
import zipfile

from api.db import make_sessionmaker, transaction
from api.keys import revoke_key
from tests.api.helpers import counts, csv_bytes


def signed_in(client, auth) -> str:
    """Sign the client in with the key of ``auth``; returns the page's CSRF token."""
    key = auth["Authorization"].split()[1]
    answer = client.post("/signin", data={"key": key, "next": "https://evil.example/x"},
                         follow_redirects=False)
    assert answer.status_code == 303 and answer.headers["location"] == "/datasets"
    cookie = answer.headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=strict" in cookie and key not in cookie
    page = client.get("/datasets")
    return re.search(r'name="csrf-token" content="([0-9a-f]{64})"', page.text).group(1)


def test_pages_need_a_session_and_a_revoked_key_ends_it(service):
    app, client, auth, _ = service
    assert client.get("/models", follow_redirects=False).headers["location"] == \
        "/signin?next=/models"
    wrong = client.post("/signin", data={"key": "tr_000000000000_" + "x" * 43})
    assert wrong.status_code == 401 and "not valid" in wrong.text
    signed_in(client, auth)
    assert client.get("/models").status_code == 200
    assert "default-src 'self'" in client.get("/models").headers["content-security-policy"]
    with transaction(make_sessionmaker(app.state.engine)) as s:
        assert revoke_key(s, auth["Authorization"].split()[1])
    assert client.get("/models", follow_redirects=False).status_code == 303
    assert client.get("/v1/datasets").status_code == 401


def test_forms_and_api_calls_by_cookie_need_the_csrf_token(service):
    _, client, auth, other = service
    token = signed_in(client, auth)
    assert client.post("/datasets", data={"name": "x"}).status_code == 403
    assert client.post("/v1/datasets", json={"name": "x"}).status_code == 403
    made = client.post("/datasets", data={"name": "web", "csrf_token": token},
                       follow_redirects=False)
    assert made.status_code == 303
    assert client.post("/v1/datasets", json={"name": "api"},
                       headers={"X-CSRF-Token": token}).status_code == 201
    # a bearer key is used as it is, whatever cookie comes along
    names = [d["name"] for d in client.get("/v1/datasets", headers=other).json()]
    assert names == []


def test_a_dropped_zip_becomes_a_dataset_all_or_nothing(service):
    app, client, auth, _ = service
    token = signed_in(client, auth)
    body = csv_bytes(n=35_000)  # > the 1 MiB cap of non-upload bodies (stored, not deflated)
    good, bad = io.BytesIO(), io.BytesIO()
    with zipfile.ZipFile(good, "w", zipfile.ZIP_STORED) as z:
        z.writestr("labels.json", '[{"file": "a_1.csv", "group": "a", "events": []}]')
        z.writestr("a_1.csv", body)
    with zipfile.ZipFile(bad, "w") as z:
        z.writestr("labels.json", '[{"file": "missing.csv", "group": "a", "events": []}]')
    assert len(good.getvalue()) > 1024 * 1024
    before = counts(app)
    refused = client.post("/datasets/import", headers={"X-CSRF-Token": token,
                                                       "Accept": "application/json"},
                          data={"name": "broken"},
                          files={"file": ("broken.zip", bad.getvalue(), "application/zip")})
    assert refused.status_code == 422 and "missing.csv" in refused.json()["detail"]
    assert counts(app) == before
    assert "broken" not in client.get("/datasets").text
    made = client.post("/datasets/import", headers={"X-CSRF-Token": token},
                       files={"file": ("from-zip.zip", good.getvalue(), "application/zip")})
    assert made.status_code == 200, made.text
    page = client.get(made.json()["href"])
    assert "from-zip" in page.text and "a_1.csv" in page.text
    no_token = client.post("/datasets/import", files={
        "file": ("x.zip", good.getvalue(), "application/zip")})
    assert no_token.status_code == 403
