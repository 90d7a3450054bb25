"""Queries of jobs, every one scoped to the caller's workspace."""

from __future__ import annotations

from collections import defaultdict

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


def unit_counts(session: Session, job_ids: list[str]) -> dict[str, dict[str, dict[str, int]]]:
    """Per job and stage: ``{"total", "done", "failed", "redelivered"}`` unit counts."""
    out: dict[str, dict[str, dict[str, int]]] = defaultdict(dict)
    if not job_ids:
        return out
    rows = session.execute(
        select(JobUnit.job_id, JobUnit.stage, func.count(),
               func.sum(case((JobUnit.status == "done", 1), else_=0)),
               func.sum(case((JobUnit.status == "failed", 1), else_=0)),
               func.sum(case((JobUnit.deliveries > 1, 1), else_=0)))
        .where(JobUnit.job_id.in_(job_ids)).group_by(JobUnit.job_id, JobUnit.stage))
    for job_id, stage, total, done, failed, redelivered in rows:
        out[job_id][stage] = {"total": total, "done": int(done or 0),
                              "failed": int(failed or 0), "redelivered": int(redelivered or 0)}
    return out


def dispatched_pending(session: Session, job_id: str) -> list[str]:
    """Ids of the job's units that may sit in the broker's queue (for a revocation hint)."""
    return list(session.scalars(select(JobUnit.id).where(
        JobUnit.job_id == job_id, JobUnit.status == "pending",
        JobUnit.dispatched_at.is_not(None))))
