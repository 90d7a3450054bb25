"""Pages of datasets and recordings: lists with counts, a dataset, the recording viewer."""

from __future__ import annotations

from collections import Counter

from fastapi import APIRouter, Request
from sqlalchemy import select
from sqlalchemy.orm import Session

from api import deps
from api.datasets import repository, service
from api.datasets.schemas import DatasetCreate
from api.db import Recording
from api.errors import Unprocessable
from api.models import repository as models

from .common import Web, WebForm, form_field, has_route, render, see_other

router = APIRouter(include_in_schema=False)


def counts(session: Session, workspace_id: str) -> dict[str, dict]:
    """Per dataset: recordings, recordings per group, events per label."""
    out: dict[str, dict] = {}
    rows = session.execute(select(Recording.dataset_id, Recording.group, Recording.events)
                           .where(Recording.workspace_id == workspace_id))
    for dataset_id, group, events in rows:
        entry = out.setdefault(dataset_id, {"recordings": 0, "groups": Counter(),
                                            "labels": Counter()})
        entry["recordings"] += 1
        entry["groups"][group] += 1
        entry["labels"].update(e["label"] for e in events)
    return out


def capabilities(request: Request) -> dict[str, bool]:
    """Which dataset routes the service has (export and delete come with the data API)."""
    return {"export": has_route(request, "GET", "/v1/datasets/{dataset_id}/export"),
            "delete": has_route(request, "DELETE", "/v1/datasets/{dataset_id}")}


@router.get("/datasets")
def datasets_page(request: Request, web: Web, db: deps.DbSession):
    rows = repository.datasets(db, web.workspace.id)
    return render(request, "datasets.html", web, datasets=rows,
                  counts=counts(db, web.workspace.id), can=capabilities(request))


@router.post("/datasets")
def create_dataset(request: Request, web: WebForm, db: deps.DbSession):
    """Create a dataset from the form (its recordings come by drag and drop)."""
    name = form_field(request, "name")
    if not name or len(name) > 200:
        raise Unprocessable("a dataset needs a name of 1 to 200 characters", field="name")
    row = service.create_dataset(db, web.workspace.id, DatasetCreate(name=name))
    return see_other(f"/datasets/{row.id}")


@router.get("/datasets/{dataset_id}")
def dataset_page(dataset_id: str, request: Request, web: Web, db: deps.DbSession):
    dataset = repository.dataset(db, web.workspace.id, dataset_id)
    recordings = repository.recordings(db, web.workspace.id, dataset.id)
    summary = counts(db, web.workspace.id).get(dataset.id)
    return render(request, "dataset.html", web, dataset=dataset, recordings=recordings,
                  summary=summary, can=capabilities(request))


@router.post("/recordings/{recording_id}/delete")
def delete_recording(recording_id: str, web: WebForm, db: deps.DbSession):
    row = repository.recording(db, web.workspace.id, recording_id)
    dataset_id = row.dataset_id
    db.delete(row)
    return see_other(f"/datasets/{dataset_id}")


@router.get("/recordings/{recording_id}")
def recording_page(recording_id: str, request: Request, web: Web, db: deps.DbSession):
    row = repository.recording(db, web.workspace.id, recording_id)
    dataset = repository.dataset(db, web.workspace.id, row.dataset_id)
    labels = sorted(counts(db, web.workspace.id).get(dataset.id, {}).get("labels", {}))
    siblings = [r.id for r in repository.recordings(db, web.workspace.id, dataset.id)]
    at = siblings.index(row.id)
    versions = [(m.name, v.version) for m in models.models(db, web.workspace.id)
                for v in models.versions(db, m.id)]
    return render(request, "recording.html", web, recording=row, dataset=dataset,
                  labels=labels or ["snap"], versions=versions,
                  previous=siblings[at - 1] if at > 0 else None,
                  next=siblings[at + 1] if at + 1 < len(siblings) else None)


@router.post("/datasets/import")
async def create_from_zip(request: Request, web: Web, db: deps.DbSession, store: deps.Store):
    """A new dataset from a dropped zip of the folder format (multipart ``name``, ``file``;
    CSRF in ``X-CSRF-Token``): created and filled in one transaction, so a zip that is
    refused leaves no dataset behind."""
    from pathlib import PurePosixPath

    from starlette.concurrency import run_in_threadpool

    from api.datasets.router import uploaded_form
    from api.signin import CSRF_HEADER, check_csrf

    check_csrf(web, request.headers.get(CSRF_HEADER))
    async with uploaded_form(request, db, store) as form:
        upload = form.files["file"]
        name = (form.fields.get("name") or "").strip() or PurePosixPath(
            upload.filename or "dataset").stem
        body = DatasetCreate(name=name[:200])

        def create_and_import():
            row = service.create_dataset(db, web.workspace.id, body)
            service.import_archive(db, store, row, upload, request.app.state.settings)
            return row

        row = await run_in_threadpool(create_and_import)
    return {"id": row.id, "href": f"/datasets/{row.id}"}
