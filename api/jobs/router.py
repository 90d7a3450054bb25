"""HTTP routes of jobs (SPEC §5). Handlers commit before they answer, so a client that
follows the Location header finds the job, and only then tell the executor."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Request, Response
from fastapi.responses import HTMLResponse

from api import deps
from api.datasets.router import PROBLEM

from . import repository, service
from .schemas import JobCreate, JobOut

router = APIRouter(prefix="/v1", tags=["jobs"])
ERRORS = {400: PROBLEM, 401: PROBLEM, 404: PROBLEM, 409: PROBLEM, 413: PROBLEM, 422: PROBLEM}


def _events(request: Request) -> service.JobEvents:
    return getattr(request.app.state, "job_events", None) or service.JobEvents()


@router.post("/jobs", status_code=202, response_model=JobOut, responses=ERRORS)
def submit_job(body: JobCreate, request: Request, response: Response,
               ws: deps.CurrentWorkspace, db: deps.DbSession, store: deps.Store):
    """Submit a search; 202 with the job (``queued`` or ``running``) and its Location."""
    submission = service.prepare(db, store, ws.id, body)
    db.commit()  # SQLite: no write lock held while the prepared data is stored
    job = service.submit(db, store, ws.id, body, submission,
                         request.app.state.settings.max_running_jobs)
    db.commit()
    _events(request).submitted()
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
    job = service.cancel_job(db, repository.job(db, ws.id, job_id))
    hinted = repository.dispatched_pending(db, job.id)
    db.commit()
    _events(request).cancelled(hinted)
    return service.views(db, [job])[0]


@router.get("/jobs/{job_id}/results", responses={**ERRORS, 200: {
    "content": {"application/json": {}}, "description": "the job result (SPEC §5)"}})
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
    job = service.succeeded(repository.job(db, ws.id, job_id), "report")
    if job.report_sha256 is None:
        final = service.final_record(db, job)
        db.commit()  # SQLite: no write lock held while plotting
        job.report_sha256 = service.render_report(store, job, final)
        db.commit()
    with store.open(job.report_sha256) as handle:
        return HTMLResponse(handle.read().decode())
