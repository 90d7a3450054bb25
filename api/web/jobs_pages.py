"""Pages of jobs: submit (procedure, profile, costs, false-alarm budget), live progress
polled by htmx, cancel, and the training report inline."""

from __future__ import annotations

import base64
import hashlib
import re

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse
from pydantic import ValidationError

from api import deps
from api.datasets import repository as datasets
from api.errors import Problem, Unprocessable
from api.jobs import repository
from api.jobs import service as jobs
from api.jobs.router import cancel_and_revoke, report_html, submit_and_dispatch
from api.jobs.schemas import JobCreate

from .common import Web, WebForm, form_field, render, see_other
from .datasets_pages import counts

router = APIRouter(include_in_schema=False)
FINAL = ("succeeded", "failed", "cancelled")
_STYLE = re.compile(r"<style>(.*?)</style>", re.S)


def _number(request: Request, name: str) -> float | None:
    raw = form_field(request, name)
    if not raw:
        return None
    try:
        return float(raw)
    except ValueError:
        raise Unprocessable(f"{name} must be a number, got {raw[:50]!r}", field=name) from None


def job_create(request: Request) -> JobCreate:
    """The submission of the jobs form, as the API's ``POST /v1/jobs`` body."""
    settings = {name: value for name in ("cost_fp", "cost_fn", "max_false_alarms_per_hour")
                if (value := _number(request, name)) is not None}
    body = {"dataset_id": form_field(request, "dataset_id"),
            "event": form_field(request, "event"),
            "procedure": form_field(request, "procedure", "staged"),
            "profile": form_field(request, "profile", "standard"),
            "seed": form_field(request, "seed", "0") or "0", "settings": settings}
    if form_field(request, "model_name"):
        body["model_name"] = form_field(request, "model_name")
    try:
        return JobCreate.model_validate(body)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise Unprocessable(f"{where}: {first['msg']}", field=where) from None


def jobs_context(db, web) -> dict:
    rows = datasets.datasets(db, web.workspace.id)
    labels = {d: sorted(c["labels"]) for d, c in counts(db, web.workspace.id).items()}
    return {"jobs": jobs.views(db, repository.jobs(db, web.workspace.id, None)),
            "datasets": rows, "labels": sorted({x for v in labels.values() for x in v}),
            "names": {d.id: d.name for d in rows}}


@router.get("/jobs")
def jobs_page(request: Request, web: Web, db: deps.DbSession):
    return render(request, "jobs.html", web, form={}, **jobs_context(db, web))


@router.post("/jobs")
def submit(request: Request, web: WebForm, db: deps.DbSession, store: deps.Store):
    """Submit the form; a refused submission shows the form again with the reason."""
    try:
        job = submit_and_dispatch(request, db, store, web.workspace.id, job_create(request))
    except Problem as exc:
        db.rollback()
        return render(request, "jobs.html", web, status_code=exc.status, error=exc.body(),
                      form=dict(request.state.form), **jobs_context(db, web))
    return see_other(f"/jobs/{job.id}")


def _job(db, web, job_id: str):
    job = repository.job(db, web.workspace.id, job_id)
    return job, jobs.views(db, [job])[0]


@router.get("/jobs/{job_id}")
def job_page(job_id: str, request: Request, web: Web, db: deps.DbSession):
    job, view = _job(db, web, job_id)
    dataset = (None if job.dataset_id is None  # the dataset was deleted since
               else datasets.dataset(db, web.workspace.id, job.dataset_id))
    model = _registered(db, job) if job.status == "succeeded" else None
    return render(request, "job.html", web, job=view, dataset=dataset, final=FINAL,
                  model=model)


def _registered(db, job):
    from sqlalchemy import select

    from api.db import Model, ModelVersion

    return db.execute(select(Model.name, ModelVersion.version).join(
        ModelVersion, ModelVersion.model_id == Model.id).where(
        ModelVersion.job_id == job.id)).first()


@router.get("/jobs/{job_id}/progress")
def job_progress(job_id: str, request: Request, web: Web, db: deps.DbSession):
    """The progress fragment htmx polls; once the job has ended it stops polling and
    reloads the page (the report and the model appear)."""
    _, view = _job(db, web, job_id)
    response = render(request, "_progress.html", web, job=view, final=FINAL)
    if view.status in FINAL and request.headers.get("hx-request"):
        response.headers["HX-Refresh"] = "true"
    return response


@router.post("/jobs/{job_id}/cancel")
def cancel(job_id: str, request: Request, web: WebForm, db: deps.DbSession):
    cancel_and_revoke(request, db, repository.job(db, web.workspace.id, job_id))
    return see_other(f"/jobs/{job_id}")


def style_hashes(html: str) -> str:
    """CSP sources for the report's own ``<style>`` blocks (hashes, not unsafe-inline)."""
    return " ".join(
        "'sha256-" + base64.b64encode(hashlib.sha256(m.encode()).digest()).decode() + "'"
        for m in _STYLE.findall(html))


@router.get("/jobs/{job_id}/report")
def report(job_id: str, web: Web, db: deps.DbSession, store: deps.Store):
    """The training report, framed by the job page: no script may run in it, its styles
    are allowed by their hashes and its figures are data: images."""
    html = report_html(db, store, repository.job(db, web.workspace.id, job_id))
    policy = (f"default-src 'none'; img-src data:; style-src {style_hashes(html) or 'none'}; "
              "frame-ancestors 'self'; base-uri 'none'; form-action 'none'")
    return HTMLResponse(html, headers={"Content-Security-Policy": policy})
