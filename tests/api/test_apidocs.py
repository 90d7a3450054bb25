"""The OpenAPI document clients can use, and /docs and /redoc offline (SPEC §5).

The document is checked as a client reads it (security, problem responses, multipart
bodies); the pages are rendered by Debian's Chromium (Playwright drives it; no browser is
downloaded) through a real ``transient serve``, recording every request the page makes.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pytest

from api.app import create_app
from api.errors import PROBLEM_JSON
from api.settings import ServiceSettings
from tests.api.helpers import csv_bytes
from tests.api.served import serving

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run", "--disable-quic"]
METHODS = ("get", "put", "post", "delete", "patch")
UNAUTHENTICATED = {"/healthz", "/readyz", "/metrics"}


@pytest.fixture(scope="module")
def document(tmp_path_factory) -> dict:
    app = create_app(ServiceSettings(data_dir=tmp_path_factory.mktemp("doc")))
    doc = app.openapi()
    app.state.engine.dispose()
    return doc


def operations(doc: dict):
    for path, item in doc["paths"].items():
        for method, op in item.items():
            if method in METHODS:
                yield path, method, op


def test_every_authenticated_operation_lists_the_bearer_scheme(document):
    scheme = document["components"]["securitySchemes"]["bearer"]
    assert scheme["type"] == "http" and scheme["scheme"] == "bearer"
    for path, method, op in operations(document):
        if path in UNAUTHENTICATED:
            assert "security" not in op, path
        else:
            assert op["security"] == [{"bearer": []}], (method, path)
            assert "401" in op["responses"], (method, path)


def test_every_error_status_answers_the_problem_schema(document):
    problem = document["components"]["schemas"]["Problem"]
    assert {"type", "title", "status", "detail", "file", "row", "column", "field",
            "errors"} <= set(problem["properties"])
    assert problem["examples"]
    seen = 0
    for path, method, op in operations(document):
        for code, response in op["responses"].items():
            if int(code) >= 400:
                media = response["content"][PROBLEM_JSON]
                assert list(response["content"]) == [PROBLEM_JSON], (method, path, code)
                assert media["schema"] == {"$ref": "#/components/schemas/Problem"}
                assert media["example"]["status"] == int(code), (method, path, code)
                seen += 1
    assert seen > 50
    assert "HTTPValidationError" not in document["components"]["schemas"]


@pytest.mark.parametrize(("path", "schema", "fields"), [
    ("/v1/datasets/{dataset_id}/recordings", "RecordingUpload",
     {"file", "group", "events", "attributes", "sample_rate_hz", "topic", "time_column",
      "time_unit", "channel_map", "resample"}),
    ("/v1/datasets/{dataset_id}/import", "ArchiveUpload", {"file"}),
    ("/v1/models/{name}/versions/{version}/detect", "DetectUpload",
     {"file", "events", "topic"}),
])
def test_every_multipart_body_is_described(document, path, schema, fields):
    body = document["paths"][path]["post"]["requestBody"]
    assert body["required"] is True
    assert body["content"]["multipart/form-data"]["schema"] == {
        "$ref": f"#/components/schemas/{schema}"}
    described = document["components"]["schemas"][schema]
    assert set(described["properties"]) == fields
    assert described["properties"]["file"] == {**described["properties"]["file"],
                                               "type": "string", "format": "binary"}
    assert "file" in described["required"]


def test_evaluate_documents_its_body_answer_and_size_limit(document):
    op = document["paths"]["/v1/models/{name}/versions/{version}/evaluate"]["post"]
    assert op["requestBody"]["content"]["application/json"]["schema"] == {
        "$ref": "#/components/schemas/EvaluateIn"}
    assert op["responses"]["200"]["content"]["application/json"]["schema"] == {
        "$ref": "#/components/schemas/EvaluateOut"}
    assert {"404", "413", "422"} <= set(op["responses"])
    assert "TRANSIENT_MAX_EVALUATE_SAMPLES" in op["description"]


def test_operation_ids_are_the_handlers_names_and_unique(document):
    ids = [op["operationId"] for _, _, op in operations(document)]
    assert len(ids) == len(set(ids))
    assert {"create_dataset", "upload_recording", "submit_job", "download_bundle"} <= set(ids)


def test_the_bundle_is_a_binary_response(document):
    ok = document["paths"]["/v1/models/{name}/versions/{version}/bundle"]["get"][
        "responses"]["200"]
    assert ok["content"] == {"application/zip": {"schema": {"type": "string",
                                                            "format": "binary"}}}


def test_the_wheel_carries_the_vendored_assets(tmp_path):
    root = Path(__file__).resolve().parents[2]
    had_build = (root / "build").exists()
    try:
        subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                        "--no-build-isolation", str(root), "-w", str(tmp_path)], check=True,
                       capture_output=True, timeout=300)
    finally:
        if not had_build:  # setuptools builds in the source tree
            shutil.rmtree(root / "build", ignore_errors=True)
    names = set(zipfile.ZipFile(next(tmp_path.glob("transient-*.whl"))).namelist())
    for asset in ("swagger-ui/swagger-ui-bundle.js", "swagger-ui/swagger-ui.css",
                  "swagger-ui/LICENSE", "redoc/redoc.standalone.js", "redoc/LICENSE"):
        assert f"api/apidocs/static/{asset}" in names


# -- the pages, through a real service ------------------------------------------------------
@pytest.fixture(scope="module")
def service_dir(tmp_path_factory):
    with serving(tmp_path_factory.mktemp("served") / "svc") as served:
        yield served.url, served.data_dir


@pytest.fixture(scope="module")
def served(service_dir) -> str:
    return service_dir[0]


def external_references(html: str, base: str) -> list[str]:
    """Every absolute URL in the page (src, href, url(...), and literal strings) whose
    host is not the service's."""
    local = urlsplit(base).netloc
    found = re.findall(r"""(?:https?:)?//[A-Za-z0-9.\-\[\]:]+""", html)
    return [u for u in found if urlsplit(u if ":" in u.split("//")[0] else "http:" + u)
            .netloc != local]


@pytest.mark.parametrize("page", ["/docs", "/redoc"])
def test_the_pages_reference_no_external_host(served, page):
    html = httpx.get(served + page).text
    assert "/docs-assets/" in html
    assert external_references(html, served) == []


def _browse(url: str, ready: str) -> tuple[int, list[str], list[str]]:
    """How many ``ready`` elements the page shows, every URL it sent a request to (not
    those its Content-Security-Policy stopped in the browser), and its console errors."""
    from playwright.sync_api import sync_playwright

    requested: list[str] = []
    blocked: list[str] = []
    errors: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page()
            page.on("request", lambda r: requested.append(r.url))
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("requestfailed", lambda r: blocked.append(r.url)
                    if r.failure in ("csp", "net::ERR_BLOCKED_BY_CSP") else None)
            page.goto(url)
            page.wait_for_selector(ready, state="attached", timeout=60_000)
            page.wait_for_load_state("networkidle")
            count = page.locator(ready).count()
        finally:
            browser.close()
    return count, [u for u in requested if u not in blocked], errors


def _outside(requested: list[str], base: str) -> list[str]:
    return [u for u in requested if not (u.startswith(base + "/") or u.startswith("data:")
                                         or u.startswith("blob:"))]


def test_swagger_ui_renders_every_operation_offline(served):
    doc = httpx.get(served + "/openapi.json").json()
    count, requested, errors = _browse(served + "/docs", ".opblock")
    assert count == sum(1 for _ in operations(doc))
    assert served + "/openapi.json" in requested
    assert _outside(requested, served) == []
    assert errors == []


def test_redoc_renders_every_operation_offline(served):
    doc = httpx.get(served + "/openapi.json").json()
    count, requested, errors = _browse(served + "/redoc", "li[data-item-id^='tag/'] li label")
    assert count == sum(1 for _ in operations(doc))
    assert _outside(requested, served) == []
    # ReDoc's footer asks for its logo on its CDN; the page's CSP stops that in the browser
    assert all("Content Security Policy" in e and "cdn.redoc.ly" in e for e in errors), errors


def test_swagger_try_it_out_authorizes_and_uploads(service_dir, tmp_path):
    from playwright.sync_api import sync_playwright

    url, data = service_dir
    key = (data / "api-key").read_text().strip()
    dataset = httpx.post(f"{url}/v1/datasets", json={"name": "from-swagger"},
                         headers={"Authorization": f"Bearer {key}"}).json()
    recording = tmp_path / "part01_rec1.csv"
    recording.write_bytes(csv_bytes())
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page()
            page.goto(url + "/docs")
            page.wait_for_selector(".opblock", timeout=60_000)
            page.click("button.authorize")
            page.locator(".modal-ux input").first.fill(key)
            page.locator(".modal-ux button.authorize").click()
            page.locator(".modal-ux button.close-modal").click()
            op = page.locator("#operations-datasets-upload_recording")
            op.locator(".opblock-summary").click()
            op.locator("button.try-out__btn").click()
            op.locator("tr[data-param-name='dataset_id'] input").fill(dataset["id"])
            op.locator("input[type=file]").set_input_files(str(recording))
            body = op.locator(".opblock-section-request-body")
            body.locator("input[type=text]").nth(0).fill("part01")  # group
            body.locator("input[type=text]").nth(1).fill('[{"label": "snap", "index": 120}]')
            op.locator("button.execute").click()
            status = op.locator(".live-responses-table .response .response-col_status")
            status.first.wait_for(timeout=60_000)
            answered = status.first.inner_text().strip()
        finally:
            browser.close()
    assert answered == "201"
    listed = httpx.get(f"{url}/v1/datasets/{dataset['id']}/recordings",
                       headers={"Authorization": f"Bearer {key}"}).json()
    assert [(r["group"], r["events"][0]["index"]) for r in listed] == [("part01", 120)]


def test_the_threshold_route_is_documented(document):
    op = document["paths"]["/v1/models/{name}/versions/{version}/threshold"]["post"]
    body = op["requestBody"]["content"]["application/json"]["schema"]
    assert body == {"$ref": "#/components/schemas/ThresholdSet"}
    assert set(document["components"]["schemas"]["ThresholdSet"]["properties"]) == {
        "threshold", "max_false_alarms_per_hour"}
    assert op["responses"]["201"]["content"]["application/json"]["schema"] == {
        "$ref": "#/components/schemas/VersionOut"}
    assert {"404", "409", "422"} <= set(op["responses"])
    assert "parent_version" in op["description"]
