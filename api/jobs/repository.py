"""Queries of jobs, every one scoped to the caller's workspace."""

from __future__ import annotations

from collections import defaultdict
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import case, func, select
from sqlalchemy.orm import Session

from api.db import Job, JobUnit
from api.db.scoping import owned


def job(session: Session, workspace_id: str, job_id: str) -> Job:
    return owned(session, Job, workspace_id, job_id, "job")


def jobs(session: Session, workspace_id: str, status: str | None = None,
         limit: int = 100) -> list[Job]:
    query = select(Job).where(Job.workspace_id == workspace_id)
    if status is not None:
        query = query.where(Job.status == status)
    return list(session.scalars(query.order_by(Job.created_at.desc(), Job.id).limit(limit)))


def running_count(session: Session, workspace_id: str) -> int:
    return session.scalar(select(func.count()).where(Job.workspace_id == workspace_id,
                                                     Job.status == "running"))


def unit_counts(session: Session, job_ids: list[str]) -> dict[str, dict[str, dict[str, Any]]]:
    """Per job and stage: ``{"total", "done", "failed", "redelivered"}`` unit counts, and
    ``done_seconds`` (the done units' run time) and ``first_started`` (the earliest start
    among the stage's units) for the ETA (:func:`api.jobs.service.eta_seconds`)."""
    out: dict[str, dict[str, dict[str, Any]]] = defaultdict(dict)
    if not job_ids:
        return out
    done = JobUnit.status == "done"
    rows = session.execute(
        select(JobUnit.job_id, JobUnit.stage, func.count(),
               func.sum(case((done, 1), else_=0)),
               func.sum(case((JobUnit.status == "failed", 1), else_=0)),
               func.sum(case((JobUnit.deliveries > 1, 1), else_=0)),
               func.sum(case((done, JobUnit.seconds), else_=0.0)),
               func.min(JobUnit.started_at))
        .where(JobUnit.job_id.in_(job_ids)).group_by(JobUnit.job_id, JobUnit.stage))
    for job_id, stage, total, done_n, failed, redelivered, seconds, first in rows:
        out[job_id][stage] = {"total": total, "done": int(done_n or 0),
                              "failed": int(failed or 0), "redelivered": int(redelivered or 0),
                              "done_seconds": float(seconds or 0.0),
                              "first_started": _aware(first)}
    return out


def _aware(moment: datetime | None) -> datetime | None:
    # an aggregate bypasses the column type: SQLite gives back naive UTC, or a string
    if isinstance(moment, str):
        moment = datetime.fromisoformat(moment)
    if moment is not None and moment.tzinfo is None:
        moment = moment.replace(tzinfo=UTC)
    return moment


def dispatched_pending(session: Session, job_id: str) -> list[str]:
    """Ids of the job's units that may sit in the broker's queue (for a revocation hint)."""
    return list(session.scalars(select(JobUnit.id).where(
        JobUnit.job_id == job_id, JobUnit.status == "pending",
        JobUnit.dispatched_at.is_not(None))))
