"""Schemathesis fuzzing of the app's own OpenAPI document, in-process through the ASGI app.

Every operation of ``/openapi.json`` is fuzzed (schemathesis' examples, coverage and
fuzzing phases; positive and negative data) three ways: with a valid API key, without one
(every ``/v1`` answer must then be an error), and with a valid key and a real dataset or
recording id in the path, so that the handlers behind the 404 are reached too. Every
response must pass ``not_a_server_error`` (no 5xx), ``response_schema_conformance`` (the
body matches the documented schema of its status) and the content-type and header
conformance checks; statuses missing from an operation's ``responses`` are collected and
asserted by the last test. Bounded (``MAX_EXAMPLES`` per operation and phase) and
deterministic (``derandomize``, no example database): well under a minute on 2 cores.
"""

from __future__ import annotations

import atexit
import io
import shutil
import tempfile
from collections import Counter
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    is_unexpected_http_status_case,
    response_headers_conformance,
    response_schema_conformance,
)

from api.app import create_app
from api.settings import ServiceSettings
from tests.api.helpers import csv_bytes

# fuzzed group names end up in plot titles (GET /v1/recordings/{id}/plot)
pytestmark = pytest.mark.filterwarnings("ignore:Glyph .* missing from font:UserWarning")

# asserted on every response
CHECKS = [not_a_server_error, response_schema_conformance, content_type_conformance,
          response_headers_conformance]
MAX_EXAMPLES = 60
FUZZ = settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True, database=None,
                suppress_health_check=list(HealthCheck), print_blob=False)
STATS: dict[str, Counter] = {}
OPERATIONS: dict[str, set[str]] = {}
UNDOCUMENTED: dict[tuple[str, int], str] = {}  # (operation, status) -> a reproduction
SAMPLES: dict[tuple[str, int], str] = {}  # (variant, status) -> the first request seen


# The schema is read from the app at import (schemathesis' lazy ``from_fixture`` loader
# fails on pytest 9: it reads ``request.node._nodeid``, which pytest 9.2 renamed). Creating
# the app touches no database; the module fixture below migrates it and adds the data.
DATA_DIR = Path(tempfile.mkdtemp(prefix="transient-fuzz-"))
atexit.register(shutil.rmtree, DATA_DIR, True)  # also when only collected
APP = create_app(ServiceSettings(data_dir=DATA_DIR, max_upload_bytes=2_000_000))
schema = schemathesis.openapi.from_asgi("/openapi.json", APP)
schema.config.generation.update(deterministic=True, database="none",
                                max_examples=MAX_EXAMPLES)


@pytest.fixture(scope="module", autouse=True)
def service():
    """The migrated database, a key, and real ids to put in paths."""
    from fastapi.testclient import TestClient

    from api.db import make_sessionmaker, transaction
    from api.db.migrate import upgrade
    from api.keys import create_workspace_with_key

    upgrade(APP.state.settings.effective_database_url)
    with transaction(make_sessionmaker(APP.state.engine)) as s:
        _, key = create_workspace_with_key(s, "fuzz")
    auth = {"Authorization": f"Bearer {key}"}
    with TestClient(APP) as client:
        ds = client.post("/v1/datasets", headers=auth, json={"name": "fuzzed"}).json()["id"]
        rec = client.post(f"/v1/datasets/{ds}/recordings", headers=auth,
                          data={"group": "p1", "events": '[{"label": "snap", "index": 50}]'},
                          files={"file": ("a.csv", io.BytesIO(csv_bytes()), "text/csv")})
        assert rec.status_code == 201, rec.text
        ids = {"dataset_id": ds, "recording_id": rec.json()["id"]}
    try:
        yield auth, ids
    finally:
        APP.state.engine.dispose()
        shutil.rmtree(DATA_DIR, ignore_errors=True)
        print("\n=== fuzz summary: calls per variant, operations reached, statuses ===")
        for variant, counts in sorted(STATS.items()):
            shown = ", ".join(f"{k}: {v}" for k, v in sorted(counts.items()))
            print(f"[fuzz] {variant:9s} {sum(counts.values()):5d} calls on "
                  f"{len(OPERATIONS[variant]):2d} operations  ({shown})")
        for (variant, status), curl in sorted(SAMPLES.items()):
            print(f"[fuzz] first {status} ({variant}): {curl}")


def _record(variant: str, case, response) -> None:
    STATS.setdefault(variant, Counter())[response.status_code] += 1
    SAMPLES.setdefault((variant, response.status_code), case.as_curl_command()[:200])
    OPERATIONS.setdefault(variant, set()).add(case.operation.label)


def _call(variant: str, case, headers=None):
    response = case.call(headers=headers)
    _record(variant, case, response)
    case.validate_response(response, checks=CHECKS, headers=headers)
    # status_code_conformance, recorded here and asserted by
    # test_every_status_answered_is_documented (raising it inside a schemathesis test would
    # fail that test however it is caught)
    if is_unexpected_http_status_case(case):
        return response  # schemathesis' own probes (e.g. TRACE -> 405), as in its check
    documented = set(case.operation.responses.status_codes)
    status = str(response.status_code)
    if not documented & {"default", status, f"{status[0]}XX"}:
        UNDOCUMENTED.setdefault((case.operation.label, response.status_code),
                                f"{variant}: {case.as_curl_command()}"[:300])
    return response


@schema.parametrize()
@FUZZ
def test_with_a_valid_key(case, service):
    auth, _ = service
    _call("key", case, headers=auth)


@schema.parametrize()
@FUZZ
def test_without_a_key(case):
    if case.headers:
        case.headers.pop("Authorization", None)
    response = _call("no-key", case)
    if case.path.startswith("/v1/"):
        assert response.status_code >= 400, response.text  # nothing without a key


# the operations with a dataset or recording id in their path, but DELETE (it would remove
# the shared recording; it is fuzzed with random ids above)
WITH_IDS = schema.include(path_regex=r"\{(dataset_id|recording_id)\}").exclude(method="DELETE")


@WITH_IDS.parametrize()
@FUZZ
def test_with_real_ids_in_the_path(case, service):
    auth, ids = service
    for name, value in ids.items():
        if name in case.path_parameters:
            case.path_parameters[name] = value
    _call("real-ids", case, headers=auth)


def test_every_status_answered_is_documented():
    if not STATS:
        pytest.skip("needs the fuzz tests above in the same run")
    shown = "\n".join(f"{op} -> {status}: {how}"
                      for (op, status), how in sorted(UNDOCUMENTED.items()))
    print(f"\n=== undocumented statuses ===\n{shown}")
    assert not UNDOCUMENTED, shown
