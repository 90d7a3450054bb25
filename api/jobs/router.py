"""HTTP routes of jobs (SPEC §5). Handlers commit before they answer, so a client that
follows the Location header finds the job, and only then tell the executor."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Request, Response
from fastapi.responses import HTMLResponse

from api import deps
from api.datasets.router import PROBLEM
from api.limits import check_job_queue
from api.webhooks.service import checked_notify_url

from . import repository, service
from .schemas import JobCreate, JobOut

router = APIRouter(prefix="/v1", tags=["jobs"])
ERRORS = {400: PROBLEM, 401: PROBLEM, 404: PROBLEM, 409: PROBLEM, 413: PROBLEM, 422: PROBLEM}


def _events(request: Request) -> service.JobEvents:
    return getattr(request.app.state, "job_events", None) or service.JobEvents()


def submit_and_dispatch(request: Request, db, store, workspace_id: str, body: JobCreate):
    """Validate, store and commit a submission, then tell the executor (the API's and the
    web app's submit both go through here)."""
    submission = service.prepare(db, store, workspace_id, body,
                                 request.app.state.settings.max_units_per_job)
    db.commit()  # SQLite: no write lock held while the prepared data is stored
    job = service.submit(db, store, workspace_id, body, submission,
                         request.app.state.settings.max_running_jobs)
    db.commit()
    _events(request).submitted()
    return job


def cancel_and_revoke(request: Request, db, job):
    """Cancel a job, commit, and send the executor its revocation hints."""
    job = service.cancel_job(db, job)
    hinted = repository.dispatched_pending(db, job.id)
    db.commit()
    _events(request).cancelled(hinted)
    return job


@router.post("/jobs", status_code=202, response_model=JobOut, responses=ERRORS)
def submit_job(body: JobCreate, request: Request, response: Response,
               ws: deps.CurrentWorkspace, db: deps.DbSession, store: deps.Store):
    """Submit a search; 202 with the job (``queued`` or ``running``) and its Location."""
    checked_notify_url(body.notify_url, ws, request.app.state.settings)
    check_job_queue(db, ws.id, request.app.state.settings)
    job = submit_and_dispatch(request, db, store, ws.id, body)
    response.headers["Location"] = f"/v1/jobs/{job.id}"
    return service.views(db, [job])[0]


@router.get("/jobs", response_model=list[JobOut], responses=ERRORS)
def list_jobs(ws: deps.CurrentWorkspace, db: deps.DbSession,
              status: Literal["queued", "running", "succeeded", "failed", "cancelled"]
              | None = None):
    """The workspace's jobs, newest first (at most 100)."""
    return service.views(db, repository.jobs(db, ws.id, status))


@router.get("/jobs/{job_id}", response_model=JobOut, responses=ERRORS)
def get_job(job_id: str, ws: deps.CurrentWorkspace, db: deps.DbSession):
    return service.views(db, [repository.job(db, ws.id, job_id)])[0]


@router.post("/jobs/{job_id}/cancel", response_model=JobOut, responses=ERRORS)
def cancel_job(job_id: str, request: Request, ws: deps.CurrentWorkspace, db: deps.DbSession):
    """Cancel a queued or running job: no unit starts after this answers (409 if the job
    has already ended)."""
    job = cancel_and_revoke(request, db, repository.job(db, ws.id, job_id))
    return service.views(db, [job])[0]


@router.delete("/jobs/{job_id}", status_code=204, responses=ERRORS)
def delete_job(job_id: str, ws: deps.CurrentWorkspace, db: deps.DbSession):
    """Delete a finished job (409 while it is queued or running, or while a model
    version it made exists)."""
    service.delete_job(db, repository.job(db, ws.id, job_id))
    return Response(status_code=204)


@router.get("/jobs/{job_id}/results", responses={**ERRORS, 200: {
    "content": {"application/json": {"schema": {"type": "object", "title": "JobResult"}}},
    "description": "the job result (SPEC §5): stages, split, warnings, selected, model"}})
def job_results(job_id: str, ws: deps.CurrentWorkspace, db: deps.DbSession,
                store: deps.Store) -> Response:
    """The job result: ``stages`` tables, ``selected`` and ``timings`` (409 until it has
    succeeded)."""
    job = service.succeeded(repository.job(db, ws.id, job_id), "result")
    with store.open(job.result_sha256) as handle:
        return Response(handle.read(), media_type="application/json")


@router.get("/jobs/{job_id}/report", response_class=HTMLResponse, responses=ERRORS)
def job_report(job_id: str, ws: deps.CurrentWorkspace, db: deps.DbSession,
               store: deps.Store) -> HTMLResponse:
    """The training report: HTML with the papers' plots (409 until it has succeeded). The
    first request renders it (seconds); later ones are served from the store."""
    return HTMLResponse(report_html(db, store, repository.job(db, ws.id, job_id)))


def report_html(db, store, job) -> str:
    """The job's report, rendered on first request and then read from the store."""
    job = service.succeeded(job, "report")
    if job.report_sha256 is None:
        final = service.final_record(db, job)
        db.commit()  # SQLite: no write lock held while plotting
        job.report_sha256 = service.render_report(store, job, final)
        db.commit()
    with store.open(job.report_sha256) as handle:
        return handle.read().decode()
