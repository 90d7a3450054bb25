"""HTTP routes of datasets and recordings (SPEC §5)."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import PurePosixPath
from typing import Annotated

from fastapi import APIRouter, Query, Request, Response
from fastapi.responses import StreamingResponse
from starlette.concurrency import run_in_threadpool

from api import deps
from api import limits as bounds
from api.errors import Conflict
from api.openapi import multipart_body
from api.uploads.multipart import FormLimits, parse_form
from core.suggestions import MAX_SUGGESTIONS

from . import export, repository, service, viewer
from .schemas import (
    DatasetCounts,
    DatasetCreate,
    DatasetOut,
    ImportOut,
    RecordingOut,
    RecordingPatch,
    SamplesOut,
    SuggestionsOut,
)

router = APIRouter(prefix="/v1", tags=["datasets"])
#: points one ``/data`` answer may hold per channel (a screen is a few thousand pixels)
MAX_VIEW_POINTS = 20_000
PROBLEM = {"content": {"application/problem+json": {}}}
ERRORS = {400: PROBLEM, 401: PROBLEM, 404: PROBLEM, 409: PROBLEM, 413: PROBLEM, 415: PROBLEM,
          422: PROBLEM}


def limits(request: Request) -> FormLimits:
    s = request.app.state.settings
    return FormLimits(max_body_bytes=s.max_upload_bytes, max_parts=s.max_multipart_parts,
                      max_field_bytes=s.max_field_bytes)


@asynccontextmanager
async def uploaded_form(request: Request, db, store) -> AsyncIterator:
    """The parsed multipart form of the request, holding a ``file`` part (422 without)."""
    db.commit()  # SQLite: release the write lock (BEGIN IMMEDIATE) while the body streams in
    async with parse_form(request, store=store, file_fields=("file",),
                          limits=limits(request)) as form:
        if "file" not in form.files:
            raise service.Unprocessable("the multipart field 'file' is required", field="file")
        yield form


@asynccontextmanager
async def uploaded_file(request: Request, db, workspace_id: str, dataset_id: str,
                        store) -> AsyncIterator[tuple]:
    """The workspace's dataset and the parsed multipart form holding a ``file`` part."""
    dataset = repository.dataset(db, workspace_id, dataset_id)
    async with uploaded_form(request, db, store) as form:
        yield dataset, form


def checked_upload(request: Request, db, store, workspace_id: str, form, *,
                   archive: bool = False) -> None:
    """The workspace's storage quota, and for one recording its columns and events, from
    the file's header and the form alone (``api.limits``), before anything is parsed."""
    settings, upload = request.app.state.settings, form.files["file"]
    bounds.check_storage(db, store, workspace_id, upload.size, settings)
    if not archive:
        suffix = PurePosixPath(upload.filename or "").suffix.lower()
        bounds.check_upload(settings, upload, form.fields, suffix)


@router.post("/datasets", status_code=201, response_model=DatasetOut, responses=ERRORS)
def create_dataset(body: DatasetCreate, ws: deps.CurrentWorkspace,
                   db: deps.DbSession, request: Request):
    bounds.check_channels(len(body.channels or ()), request.app.state.settings)
    return service.create_dataset(db, ws.id, body)


#: recordings per page of ``GET /v1/datasets/{id}/recordings`` by default, and at most
PAGE_DEFAULT, PAGE_MAX = 500, 1000


def summarised(db, workspace_id: str, rows: list, dataset_id: str | None = None
               ) -> list[DatasetOut]:
    """The datasets with their counts of recordings, groups and events per label."""
    counts = repository.summaries(db, workspace_id, dataset_id)
    return [DatasetOut.model_validate(row).model_copy(
        update={"counts": DatasetCounts(**counts.get(row.id, {}))}) for row in rows]


@router.get("/datasets", response_model=list[DatasetOut], responses=ERRORS)
def list_datasets(ws: deps.CurrentWorkspace, db: deps.DbSession):
    """The workspace's datasets with their counts."""
    return summarised(db, ws.id, repository.datasets(db, ws.id))


@router.get("/datasets/{dataset_id}", response_model=DatasetOut, responses=ERRORS)
def get_dataset(dataset_id: str, ws: deps.CurrentWorkspace,
                db: deps.DbSession):
    """The dataset with its counts of recordings, groups and events per label."""
    return summarised(db, ws.id, [repository.dataset(db, ws.id, dataset_id)], dataset_id)[0]


@router.delete("/datasets/{dataset_id}", status_code=204, responses=ERRORS)
def delete_dataset(dataset_id: str, ws: deps.CurrentWorkspace, db: deps.DbSession):
    """Delete the dataset and its recordings (409 while a queued or running job uses it).
    Its jobs and models stay; stored files no row refers to any more are swept."""
    row = repository.dataset(db, ws.id, dataset_id)
    busy = [job.id for job in repository.active_jobs(db, ws.id, row.id)]
    if busy:
        raise Conflict(f"{len(busy)} queued or running job(s) use this dataset "
                       f"({', '.join(busy)}); cancel them (POST /v1/jobs/{{id}}/cancel) or "
                       "wait until they end", field="dataset_id", job_ids=busy)
    db.delete(row)
    return Response(status_code=204)


@router.get("/datasets/{dataset_id}/export", response_class=StreamingResponse,
            responses={**ERRORS, 200: {"content": {"application/zip": {}},
                                       "description": "the folder format, zipped"}})
def export_dataset(dataset_id: str, ws: deps.CurrentWorkspace, db: deps.DbSession,
                   store: deps.Store):
    """The dataset as a zip of the folder format (labels.json and the files as uploaded,
    attributes kept): importing it gives the same recordings (same sha256 and labels)."""
    dataset = repository.dataset(db, ws.id, dataset_id)
    rows = repository.recordings(db, ws.id, dataset_id)
    db.commit()  # SQLite: no lock held while the zip is written
    name = "".join(c if c.isalnum() or c in "._-" else "_" for c in dataset.name)
    return StreamingResponse(export.chunks(export.export_zip(store, rows)),
                             media_type="application/zip", headers={
                                 "Content-Disposition": f'attachment; filename="{name}.zip"'})


@router.post("/datasets/{dataset_id}/recordings", status_code=201,
             response_model=RecordingOut, responses={**ERRORS, 200: {
                 "model": RecordingOut, "description": "the same bytes were stored already"}},
             openapi_extra=multipart_body("RecordingUpload"))
async def upload_recording(dataset_id: str, request: Request, response: Response,
                           ws: deps.CurrentWorkspace,
                           db: deps.DbSession,
                           store: deps.Store):
    """Upload one recording (multipart: ``file``, ``group``, ``events`` JSON, ``topic``).

    The same bytes again answer 200 with the existing recording."""
    async with uploaded_file(request, db, ws.id, dataset_id, store) as (dataset, form):
        checked_upload(request, db, store, ws.id, form)
        # parsing and hashing are CPU and disk work: keep them off the event loop
        row, created = await run_in_threadpool(service.ingest_upload, db, store, dataset,
                                               form.files["file"], form.fields)
    if not created:
        response.status_code = 200
    return row


@router.get("/datasets/{dataset_id}/recordings", response_model=list[RecordingOut],
            responses={**ERRORS, 200: {"description": "a page of recordings", "headers": {
                "X-Next-Cursor": {"schema": {"type": "string"}, "description":
                                  "the cursor of the next page (absent on the last)"}}}})
def list_recordings(dataset_id: str, response: Response, ws: deps.CurrentWorkspace,
                    db: deps.DbSession,
                    limit: Annotated[int, Query(ge=1, le=PAGE_MAX)] = PAGE_DEFAULT,
                    cursor: Annotated[str | None, Query(max_length=36)] = None):
    """The dataset's recordings in upload order, ``limit`` per page; the
    ``X-Next-Cursor`` header gives the ``cursor`` of the next page."""
    repository.dataset(db, ws.id, dataset_id)
    rows, following = repository.recordings_page(db, ws.id, dataset_id, limit=limit,
                                                 cursor=cursor)
    if following is not None:
        response.headers["X-Next-Cursor"] = following
    return rows


@router.get("/recordings/{recording_id}", response_model=RecordingOut, responses=ERRORS)
def get_recording(recording_id: str, ws: deps.CurrentWorkspace,
                  db: deps.DbSession):
    return repository.recording(db, ws.id, recording_id)


@router.patch("/recordings/{recording_id}", response_model=RecordingOut, responses=ERRORS)
def relabel_recording(recording_id: str, patch: RecordingPatch,
                      ws: deps.CurrentWorkspace,
                      db: deps.DbSession, request: Request):
    bounds.check_events(len(patch.events or ()), request.app.state.settings)
    return service.relabel(db, repository.recording(db, ws.id, recording_id), patch)


@router.delete("/recordings/{recording_id}", status_code=204, responses=ERRORS)
def delete_recording(recording_id: str, ws: deps.CurrentWorkspace,
                     db: deps.DbSession):
    db.delete(repository.recording(db, ws.id, recording_id))
    return Response(status_code=204)



@router.post("/datasets/{dataset_id}/import", status_code=201, response_model=ImportOut,
             responses=ERRORS, openapi_extra=multipart_body("ArchiveUpload"))
async def import_recordings(dataset_id: str, request: Request, ws: deps.CurrentWorkspace,
                            db: deps.DbSession, store: deps.Store):
    """Bulk upload: a zip in the folder format (multipart field ``file``); all or nothing."""
    async with uploaded_file(request, db, ws.id, dataset_id, store) as (dataset, form):
        checked_upload(request, db, store, ws.id, form, archive=True)
        rows, created = await run_in_threadpool(service.import_archive, db, store, dataset,
                                                form.files["file"], request.app.state.settings)
    return {"created": created, "existing": len(rows) - created, "recordings": rows}


@router.get("/recordings/{recording_id}/plot", responses={
    **ERRORS, 200: {"content": {"image/png": {}}, "description": "the channels and events"}})
def plot_recording(recording_id: str, ws: deps.CurrentWorkspace, db: deps.DbSession,
                   store: deps.Store) -> Response:
    """A PNG of the recording's channels over time with its events marked."""
    row = released(db, repository.recording(db, ws.id, recording_id))
    return Response(service.plot_png(store, row), media_type="image/png")


def released(db, row):
    """The row, with the request's transaction ended: SQLite holds no write lock while the
    array is read (rows stay readable after commit)."""
    db.commit()
    return row


@router.get("/recordings/{recording_id}/data", response_model=SamplesOut, responses=ERRORS)
def recording_data(recording_id: str, ws: deps.CurrentWorkspace, db: deps.DbSession,
                   store: deps.Store,
                   start: Annotated[int, Query(ge=0)] = 0,
                   stop: Annotated[int | None, Query(ge=1)] = None,
                   max_points: Annotated[int, Query(ge=2, le=MAX_VIEW_POINTS)] = 4000,
                   channels: Annotated[str | None, Query(max_length=10_000)] = None):
    """Samples for a viewer: every sample of ``[start, stop)`` when it holds at most
    ``max_points``, else the minimum and maximum of each of ``max_points / 2`` buckets.
    ``channels``: a comma-separated subset (default: all)."""
    row = released(db, repository.recording(db, ws.id, recording_id))
    return viewer.samples(store, row, start=start, stop=stop, max_points=max_points,
                          channels=channels)


@router.get("/recordings/{recording_id}/suggestions", response_model=SuggestionsOut,
            responses=ERRORS)
def recording_suggestions(recording_id: str, ws: deps.CurrentWorkspace, db: deps.DbSession,
                          store: deps.Store,
                          label: Annotated[str, Query(min_length=1, max_length=100)],
                          limit: Annotated[int, Query(ge=1, le=MAX_SUGGESTIONS)] = 10):
    """Suggested event indices of ``label``: change points of the standardised derivative
    of the channels, strongest first, leaving out events of that label already there."""
    row = released(db, repository.recording(db, ws.id, recording_id))
    return viewer.suggestions(store, row, label=label, limit=limit)
