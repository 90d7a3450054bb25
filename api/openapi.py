"""The OpenAPI document clients can use (SPEC §5): security, multipart bodies, problems.

FastAPI builds the document from the routes; :func:`document` then completes what it
cannot see:

- every error status (4xx/5xx) of every operation answers the ``Problem`` component
  (RFC 9457, ``application/problem+json``), FastAPI's own 422 ``HTTPValidationError``
  included (the app renders validation errors as problems too), and an authenticated
  operation lists 401 and 429 (the rate limit of its key, ``api.limits``);
- a success body declared by its media type alone (a zip, a PNG, HTML) is typed as a
  file or text;
- the upload routes parse their multipart body themselves (``api.uploads.multipart``,
  streaming with limits), so FastAPI sees no body; they declare it with
  :func:`multipart_body`, whose schemas (``RecordingUpload``, ``ArchiveUpload``,
  ``DetectUpload``) live here as components, so a generated client and Swagger's
  "Try it out" can upload.

The bearer scheme itself comes from :data:`BEARER`, the dependency that reads the key
(``api.deps.workspace``): every operation that needs a key lists it.
"""

from __future__ import annotations

from http import HTTPStatus
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from fastapi.routing import APIRoute
from fastapi.security import HTTPBearer

from api.errors import PROBLEM_JSON

BEARER = HTTPBearer(
    auto_error=False, scheme_name="bearer", bearerFormat="API key",
    description="An API key of the workspace: `Authorization: Bearer <key>`. `transient "
                "serve` writes the first one to `<data-dir>/api-key`; `transient keys "
                "create --workspace NAME` makes more.")

PROBLEM_REF = {"$ref": "#/components/schemas/Problem"}

PROBLEM_SCHEMA: dict[str, Any] = {
    "title": "Problem",
    "type": "object",
    "description": "RFC 9457 problem details. `file`, `row`, `column` and `field` name "
                   "where the problem is when it is in the input; other members may "
                   "follow (e.g. `existing_id`, `status_of_job`).",
    "required": ["type", "title", "status", "detail"],
    "properties": {
        "type": {"type": "string", "description": "always `about:blank`"},
        "title": {"type": "string", "description": "the status's short name"},
        "status": {"type": "integer", "description": "the HTTP status"},
        "detail": {"type": "string", "description": "what is wrong and what to do"},
        "file": {"type": "string", "description": "the file (or zip member) at fault"},
        "row": {"type": "integer", "description": "the file's row (1 = the header)"},
        "column": {"type": "string", "description": "the file's column"},
        "field": {"type": "string",
                  "description": "the request field, e.g. `events[0].index`"},
        "errors": {"type": "array", "description": "every validation error, at most 20",
                   "items": {"type": "object", "properties": {
                       "loc": {"type": "array",
                               "items": {"anyOf": [{"type": "string"},
                                                   {"type": "integer"}]}},
                       "msg": {"type": "string"}}}},
    },
    "additionalProperties": True,
    "examples": [{"type": "about:blank", "title": "Unprocessable content", "status": 422,
                  "detail": "no event labelled 'snapp' in the dataset; its labels: "
                            "['snap']", "field": "event"}],
}

_FILE = {"type": "string", "format": "binary"}
_EVENTS = {"type": "string", "description": "JSON array of events `{label, index}`, "
                                            "`{label, t}` (seconds from the first sample) "
                                            "or both (within half a sample); other keys "
                                            "are kept as the event's attributes",
           "examples": ['[{"label": "snap", "index": 612}]']}
_TOPIC = {"type": "string", "description": "ROS 2 bags and MCAP files: the topic to read "
                                           "(WrenchStamped → Fx..Tz, JointState → effort)"}

#: the multipart bodies the upload routes parse themselves
MULTIPART_SCHEMAS: dict[str, dict[str, Any]] = {
    "RecordingUpload": {
        "title": "RecordingUpload", "type": "object", "required": ["file", "group"],
        "description": "One recording: CSV, NPZ, Parquet, a ROS 2 bag or an MCAP file.",
        "properties": {
            "file": {**_FILE, "description": "the recording"},
            "group": {"type": "string", "description": "the part or object it was "
                                                      "recorded with (splits are by group)",
                      "examples": ["part03"]},
            "events": _EVENTS,
            # no examples on the optional fields: Swagger's "Try it out" would send them
            "attributes": {"type": "string", "description": "JSON object of scalars kept "
                                                           "with the recording, e.g. "
                                                           '`{"operator": "anna"}`'},
            "sample_rate_hz": {"type": "string", "description": "the file's rate in Hz (a "
                                                               "number), when it has no "
                                                               "time column"},
            "topic": _TOPIC,
            "time_column": {"type": "string", "description": "CSV: the time column's name "
                                                            "(default `t`, or `timestamp`)"},
            "time_unit": {"type": "string", "enum": ["s", "ms", "us", "ns"],
                          "description": "CSV: the time column's unit"},
            "channel_map": {"type": "string", "description": "JSON object, file column → "
                                                            "dataset channel: selects, "
                                                            "renames and reorders, e.g. "
                                                            '`{"force_z": "Fz", '
                                                            '"torque_y": "Ty"}`'},
            "resample": {"type": "boolean", "description": "resample a file at another "
                                                          "rate to the dataset's"},
        },
    },
    "ArchiveUpload": {
        "title": "ArchiveUpload", "type": "object", "required": ["file"],
        "description": "A zip of the folder format: `labels.json` and the files it names.",
        "properties": {"file": {**_FILE, "description": "the zip"}},
    },
    "DetectUpload": {
        "title": "DetectUpload", "type": "object", "required": ["file"],
        "description": "A recording to run the detector on; with events, the stream "
                       "replay is reported too. Nothing is stored.",
        "properties": {"file": {**_FILE, "description": "the recording"},
                       "events": _EVENTS, "topic": _TOPIC},
    },
}


def _blank_optional_fields(schema: dict[str, Any]) -> dict[str, Any]:
    """Swagger UI's "Try it out" fills a form field with its example, or a sample of its
    type ("string", 0, true) that it would then send: optional fields get an empty
    example, so only what the user types is sent."""
    required = set(schema.get("required", ()))
    for name, prop in schema["properties"].items():
        if name in required:
            continue
        if prop.get("type") == "string":
            shown = prop.pop("examples", None)
            if shown:
                prop["description"] += f", e.g. `{shown[0]}`"
            prop["example"] = ""
        elif prop.get("type") == "boolean":
            prop["example"] = None  # the select then starts on its blank choice
    return schema


for _schema in MULTIPART_SCHEMAS.values():
    _blank_optional_fields(_schema)


def operation_id(route: APIRoute) -> str:
    """An operation's id is its handler's name (``create_dataset``), so that generated
    clients have readable function names; handlers' names are unique in the app."""
    return route.name


def multipart_body(schema: str) -> dict[str, Any]:
    """``openapi_extra`` of a route that parses the multipart body ``schema`` itself."""
    if schema not in MULTIPART_SCHEMAS:
        raise KeyError(f"no multipart schema {schema!r}")
    return {"requestBody": {"required": True, "content": {"multipart/form-data": {
        "schema": {"$ref": f"#/components/schemas/{schema}"},
        "encoding": {"file": {"contentType": "application/octet-stream"}}}}}}


def binary(media_type: str, description: str) -> dict[str, Any]:
    """A response (or 200 entry of ``responses``) whose body is a file."""
    return {"description": description,
            "content": {media_type: {"schema": {"type": "string", "format": "binary"}}}}


#: an example problem of each status, as the service words them
EXAMPLES: dict[int, dict[str, Any]] = {
    400: {"title": "Malformed multipart body", "detail": "the body ended before the "
                                                         "closing boundary"},
    401: {"title": "Unauthorized",
          "detail": "a valid API key is required: Authorization: Bearer <key>"},
    404: {"title": "Not found", "detail": "no such dataset in this workspace"},
    409: {"title": "Conflict", "detail": "the job is running; its result exists once it has "
                                         "succeeded", "status_of_job": "running"},
    413: {"title": "Payload too large", "detail": "the request body exceeds 1073741824 bytes"},
    415: {"title": "Unsupported media type", "detail": "expected multipart/form-data"},
    422: {"title": "Unprocessable content", "detail": "part03_rec2.csv, row 7, column Fz: "
                                                      "'abc' is not a number",
          "file": "part03_rec2.csv", "row": 7, "column": "Fz"},
    429: {"title": "Too many requests", "detail": "too many requests with this key: at most "
          "50 a second (bursts of 500; TRANSIENT_RATE_LIMIT_PER_S)", "retry_after": 1,
          "limit": "rate_limit_per_s"},
    503: {"title": "Service unavailable", "detail": "not ready: the database is away"},
}


def _problem_response(status: int, existing: dict[str, Any] | None) -> dict[str, Any]:
    description = (existing or {}).get("description")
    if not description or description in ("Additional Response", "Validation Error"):
        description = HTTPStatus(status).phrase
    media: dict[str, Any] = {"schema": PROBLEM_REF}
    if status in EXAMPLES:
        media["example"] = {"type": "about:blank", "status": status, **EXAMPLES[status]}
    return {"description": description, "content": {PROBLEM_JSON: media}}


def _typed_content(response: dict[str, Any]) -> None:
    """A success body a route declared by media type alone gets its type: text, or a file
    (``application/zip``, ``image/png``, …), so generated clients read it as such; the
    untyped JSON that FastAPI adds beside such a body (the default response class) goes."""
    content = response.get("content", {})
    if len(content) > 1 and content.get("application/json", {}).get("schema", {}) == {}:
        content.pop("application/json", None)
    for media, entry in content.items():
        if entry.get("schema") or media == "application/json" or media.endswith("+json"):
            continue
        entry["schema"] = ({"type": "string"} if media.startswith("text/")
                           else {"type": "string", "format": "binary"})


def _complete_operation(operation: dict[str, Any]) -> None:
    responses = operation.setdefault("responses", {})
    if operation.get("security"):
        responses.setdefault("401", {})
        responses.setdefault("429", {})
    for code in list(responses):
        if code.isdigit() and int(code) >= 400:
            responses[code] = _problem_response(int(code), responses[code])
        else:
            _typed_content(responses[code])


def _drop_unused(schema: dict[str, Any]) -> None:
    import json

    components = schema["components"]["schemas"]
    for name in ("HTTPValidationError", "ValidationError"):
        rest = {k: v for k, v in schema.items() if k != "components"}
        others = {k: v for k, v in components.items() if k != name}
        if f'"#/components/schemas/{name}"' not in json.dumps([rest, others]):
            components.pop(name, None)


def document(app: FastAPI) -> dict[str, Any]:
    """The app's OpenAPI document, completed as the module docstring says (cached)."""
    if app.openapi_schema:
        return app.openapi_schema
    schema = get_openapi(title=app.title, version=app.version, description=app.description,
                         routes=app.routes, tags=getattr(app, "openapi_tags", None))
    components = schema.setdefault("components", {})
    components.setdefault("schemas", {}).update({"Problem": PROBLEM_SCHEMA,
                                                 **MULTIPART_SCHEMAS})
    for path in schema.get("paths", {}).values():
        for method, operation in path.items():
            if method in ("get", "put", "post", "delete", "patch", "head", "options"):
                _complete_operation(operation)
    _drop_unused(schema)
    app.openapi_schema = schema
    return schema


def install(app: FastAPI) -> None:
    """Make ``app.openapi()`` (``/openapi.json``) serve :func:`document`."""
    app.openapi = lambda: document(app)  # type: ignore[method-assign]
