"""HTTP routes of the model registry (SPEC §5). A ``{version}`` is a number or an alias."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Header, Path, Request, Response
from fastapi.responses import FileResponse
from starlette.concurrency import run_in_threadpool

from api import deps
from api.datasets.router import PROBLEM, uploaded_form
from api.openapi import binary, multipart_body

from . import repository, service
from .schemas import ALIAS, MODEL_NAME, AliasOut, AliasSet, DetectOut, ModelOut, VersionOut

router = APIRouter(prefix="/v1", tags=["models"])
ERRORS = {400: PROBLEM, 401: PROBLEM, 404: PROBLEM, 413: PROBLEM, 422: PROBLEM}
ModelName = Annotated[str, Path(pattern=MODEL_NAME)]


@router.get("/models", response_model=list[ModelOut], responses=ERRORS)
def list_models(ws: deps.CurrentWorkspace, db: deps.DbSession):
    return service.model_views(db, repository.models(db, ws.id))


@router.get("/models/{name}/versions", response_model=list[VersionOut], responses=ERRORS)
def list_versions(name: ModelName, ws: deps.CurrentWorkspace, db: deps.DbSession):
    """Every version of the model, newest first."""
    model = repository.model(db, ws.id, name)
    return service.version_views(db, model, repository.versions(db, model.id))


@router.get("/models/{name}/versions/{version}", response_model=VersionOut, responses=ERRORS)
def get_version(name: ModelName, version: str, ws: deps.CurrentWorkspace, db: deps.DbSession):
    model = repository.model(db, ws.id, name)
    return service.version_views(db, model, [repository.version(db, model, version)])[0]


def _matches(if_none_match: str | None, etag: str) -> bool:
    if not if_none_match:
        return False
    tags = {t.strip().removeprefix("W/") for t in if_none_match.split(",")}
    return "*" in tags or etag in tags


@router.get("/models/{name}/versions/{version}/bundle", response_model=None,
            response_class=Response,
            responses={**ERRORS, 200: binary("application/zip", "the bundle (SPEC §4)"),
                       304: {"description": "the client's copy (If-None-Match) is current"}})
def download_bundle(name: ModelName, version: str, ws: deps.CurrentWorkspace,
                    db: deps.DbSession, store: deps.Store,
                    if_none_match: Annotated[str | None, Header()] = None) -> Response:
    """The version's bundle, byte-identical on every download; ``ETag`` is its sha256."""
    model = repository.model(db, ws.id, name)
    row = repository.version(db, model, version)
    etag = f'"{row.bundle_sha256}"'
    if _matches(if_none_match, etag):
        return Response(status_code=304, headers={"ETag": etag})
    return FileResponse(store.path_of(row.bundle_sha256), media_type="application/zip",
                        filename=service.bundle_file_name(model, row),
                        headers={"ETag": etag, "Cache-Control": "private, no-cache"})


@router.put("/models/{name}/aliases/{alias}", response_model=AliasOut, responses=ERRORS)
def put_alias(name: ModelName, alias: Annotated[str, Path(pattern=ALIAS)], body: AliasSet,
              ws: deps.CurrentWorkspace, db: deps.DbSession):
    """Point ``alias`` (e.g. ``production``) at a version; it may move later."""
    return service.set_alias(db, repository.model(db, ws.id, name), alias, body.version)


@router.delete("/models/{name}/aliases/{alias}", status_code=204,
               responses={**ERRORS, 409: PROBLEM})
def delete_alias(name: ModelName, alias: Annotated[str, Path(pattern=ALIAS)],
                 ws: deps.CurrentWorkspace, db: deps.DbSession):
    """Delete the alias (its version stays)."""
    service.delete_alias(db, repository.model(db, ws.id, name), alias)
    return Response(status_code=204)


@router.delete("/models/{name}/versions/{version}", status_code=204,
               responses={**ERRORS, 409: PROBLEM})
def delete_version(name: ModelName, version: str, ws: deps.CurrentWorkspace,
                   db: deps.DbSession):
    """Delete a version (409 while an alias points at it)."""
    model = repository.model(db, ws.id, name)
    service.delete_version(db, model, repository.version(db, model, version))
    return Response(status_code=204)


@router.post("/models/{name}/versions/{version}/detect", response_model=DetectOut,
             responses={**ERRORS, 413: PROBLEM, 415: PROBLEM},
             openapi_extra=multipart_body("DetectUpload"))
async def detect(name: ModelName, version: str, request: Request, ws: deps.CurrentWorkspace,
                 db: deps.DbSession, store: deps.Store):
    """Run the version on an uploaded recording (multipart ``file``, optional ``events``
    JSON and ``topic``): its detections and, with events, the stream-replay outcome.
    Nothing is stored."""
    model = repository.model(db, ws.id, name)
    row = repository.version(db, model, version)
    async with uploaded_form(request, db, store) as form:
        return await run_in_threadpool(service.detect, store, model, row, form.files["file"],
                                       form.fields)
