"""The life of a job's units in the database, the same for every executor.

A unit row is claimed by one worker at a time under a lease (``lease_until``) that the
worker renews while it runs; a worker that dies stops renewing, the lease expires and the
unit is claimable again. Each claim counts as a delivery; a unit delivered
``max_deliveries`` times without finishing fails, and its job with it, instead of looping.
The record is written by an idempotent update on (job, stage, key). Cancellation is the
job row's status: claims read it under a shared row lock, so no unit starts after a cancel
has committed.

These functions only read, add and flush; the caller's transaction commits (the task or
request boundary). PostgreSQL claims with ``FOR UPDATE SKIP LOCKED``; SQLite has one writer
at a time (``BEGIN IMMEDIATE``), which serialises claims.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import func, or_, select, update
from sqlalchemy.orm import Session, object_session

from api.db import Job, JobUnit, Workspace
from api.db.models import utcnow
from api.webhooks.service import job_ended


@dataclass(frozen=True)
class Claim:
    """What a worker needs to run one unit it has claimed."""

    unit_id: str
    job_id: str
    token: str
    stage: str
    key: str
    task: dict[str, Any]
    spec: dict[str, Any]
    prepared_sha256: str
    deliveries: int

    @property
    def unit(self) -> dict[str, Any]:
        return {"stage": self.stage, "key": self.key, "task": self.task}


def _claimable(now: datetime):
    return or_(JobUnit.status == "pending",
               (JobUnit.status == "running") & (JobUnit.lease_until < now))


def claim(session: Session, *, worker: str, lease_s: float, max_deliveries: int,
          unit_id: str | None = None) -> Claim | None:
    """Claim ``unit_id`` (a broker's hint) or else the next claimable unit, fairly: of the
    workspace whose units were claimed least recently (round-robin across workspaces, so
    one workspace's queue cannot hold every worker), then of its oldest running job; None
    if there is nothing to run (or the unit is held, done or cancelled)."""
    now = utcnow()
    # a hinted unit waits for a lock held by a short sweep instead of skipping it (the hint
    # would be lost); a free claim skips units other claimers hold
    query = (select(JobUnit).join(Job, Job.id == JobUnit.job_id)
             .where(_claimable(now), Job.status == "running")
             .with_for_update(skip_locked=unit_id is None, of=JobUnit))
    if unit_id is not None:
        query = query.where(JobUnit.id == unit_id)
    else:
        query = (query.join(Workspace, Workspace.id == Job.workspace_id)
                 .order_by(Workspace.last_claim_at.is_not(None), Workspace.last_claim_at,
                           Job.created_at, Job.id, JobUnit.seq).limit(1))
    unit = session.scalars(query).first()
    if unit is None:
        return None
    # the job row under a shared lock: a cancel committed before this point is seen here
    job = session.scalars(select(Job).where(Job.id == unit.job_id)
                          .with_for_update(read=True)).one()
    if job.status != "running":
        return None
    if unit.deliveries >= max_deliveries:
        _over_cap(unit, max_deliveries)  # its job fails in fail_jobs_of_failed_units
        return None
    unit.status, unit.token, unit.worker = "running", str(uuid.uuid4()), worker
    unit.deliveries += 1
    unit.lease_until = now + timedelta(seconds=lease_s)
    unit.started_at = now
    session.execute(update(Workspace).where(Workspace.id == job.workspace_id)
                    .values(last_claim_at=now))
    session.flush()
    return Claim(unit.id, job.id, unit.token, unit.stage, unit.key, unit.task, job.spec,
                 job.prepared_sha256, unit.deliveries)


def renew(session: Session, claim: Claim, lease_s: float) -> bool:
    """Extend the lease; False when the unit is no longer this claim's or its job stopped."""
    held = session.execute(
        update(JobUnit).where(JobUnit.id == claim.unit_id, JobUnit.token == claim.token,
                              JobUnit.status == "running")
        .values(lease_until=utcnow() + timedelta(seconds=lease_s))).rowcount
    status = session.scalar(select(Job.status).where(Job.id == claim.job_id))
    return bool(held) and status == "running"


def job_running(session: Session, job_id: str) -> bool:
    """Whether the job is still running (a deleted job is not)."""
    return session.scalar(select(Job.status).where(Job.id == job_id)) == "running"


def record(session: Session, claim: Claim, result: dict[str, Any], seconds: float) -> int:
    """Store the unit's record unless it already has one (records are deterministic, so a
    second run's record is the same). Returns how many units of its stage are still
    unfinished after it, or -1 if the record was there already.

    The job row is locked first, so the recorders of one job take turns: of two units
    finishing at once, the second one sees the first one's record, and exactly the last
    recorder of a stage sees 0 and reduces it."""
    session.scalars(select(Job.id).where(Job.id == claim.job_id).with_for_update()).one()
    stored = session.execute(
        update(JobUnit).where(JobUnit.id == claim.unit_id,
                              JobUnit.status.in_(("pending", "running")))
        .values(status="done", record=result, seconds=seconds, finished_at=utcnow(),
                lease_until=None, token=None)).rowcount
    if not stored:
        return -1
    return session.scalar(select(func.count()).where(
        JobUnit.job_id == claim.job_id, JobUnit.stage == claim.stage,
        JobUnit.status != "done"))


def release(session: Session, claim: Claim, *, refund: bool = True) -> bool:
    """Hand a claimed unit back because its worker is shutting down: pending again at once
    (not ``running`` until its lease expires), its outbox entry reset so the relay
    publishes it again, and — with ``refund`` — its delivery not counted, since a shutdown
    is not a crash and must not bring the unit closer to the delivery cap. Only if the
    unit is still running under this claim's token (a record, or another delivery after a
    lapsed lease, stands). Returns whether it was handed back."""
    values: dict[str, Any] = {"status": "pending", "token": None, "lease_until": None,
                              "dispatched_at": None}
    if refund:
        values["deliveries"] = JobUnit.deliveries - 1
    return bool(session.execute(
        update(JobUnit).where(JobUnit.id == claim.unit_id, JobUnit.token == claim.token,
                              JobUnit.status == "running")
        .values(**values)).rowcount)


def _over_cap(unit: JobUnit, max_deliveries: int) -> None:
    unit.status, unit.finished_at, unit.lease_until = "failed", utcnow(), None
    unit.error = (f"unit {unit.stage}:{unit.key} was delivered {unit.deliveries} times "
                  f"without finishing (its worker died or hit the time limit; last worker "
                  f"{unit.worker}); the delivery cap is {max_deliveries}")


def fail_claim(session: Session, claim: Claim, reason: str) -> None:
    """The unit's code raised: a deterministic error, so it fails at once (no redelivery).

    Locks the job row before the unit row, the order every writer of both follows."""
    job = session.scalars(select(Job).where(Job.id == claim.job_id).with_for_update()).one()
    unit = session.get(JobUnit, claim.unit_id)
    if unit.status != "running" or unit.token != claim.token:
        return  # another delivery holds or finished the unit: its outcome stands
    unit.status, unit.error, unit.finished_at, unit.lease_until = (
        "failed", reason, utcnow(), None)
    if job.status == "running":
        _stop(job, "failed", reason)
    session.flush()


def fail_jobs_of_failed_units(session: Session) -> list[str]:
    """Running jobs with a failed unit (over the delivery cap) end ``failed`` with its reason."""
    failed = []
    rows = session.execute(
        select(Job.id, func.min(JobUnit.error)).join(JobUnit, JobUnit.job_id == Job.id)
        .where(Job.status == "running", JobUnit.status == "failed").group_by(Job.id)).all()
    for job_id, reason in rows:
        job = session.scalars(select(Job).where(Job.id == job_id).with_for_update()).one()
        if job.status == "running":
            _stop(job, "failed", reason)
            failed.append(job_id)
    session.flush()
    return failed


def cancel(session: Session, job: Job) -> Job:
    """Cancel a queued or running job (a final job is left as it is)."""
    session.refresh(job, with_for_update=True)
    if job.status in ("queued", "running"):
        _stop(job, "cancelled", None)  # the time is taken under the lock, after every
        job.cancelled_at = job.finished_at  # claim that committed before this cancel
        session.flush()
    return job


def _stop(job: Job, status: str, error: str | None) -> None:
    """End the job; its unfinished units stay as they are and are never claimed again
    (claims, leases and dispatch all look at running jobs only). Its webhook joins the
    outbox in the same transaction."""
    job.status, job.error, job.finished_at = status, error, utcnow()
    job_ended(object_session(job), job)


# -- the supervisor's sweeps ------------------------------------------------------------
def promote_queued(session: Session, max_running: int) -> list[str]:
    """Start queued jobs, oldest first, while their workspace runs fewer than
    ``max_running``; the workspace row's lock serialises concurrent promoters."""
    started = []
    waiting = session.scalars(select(Job.workspace_id).where(Job.status == "queued")
                              .group_by(Job.workspace_id)).all()
    for workspace_id in waiting:
        session.scalars(select(Workspace).where(Workspace.id == workspace_id)
                        .with_for_update()).one()
        running = session.scalar(select(func.count()).where(
            Job.workspace_id == workspace_id, Job.status == "running"))
        free = max_running - running
        if free <= 0:
            continue
        queued = session.scalars(select(Job).where(Job.workspace_id == workspace_id,
                                                   Job.status == "queued")
                                 .order_by(Job.created_at, Job.id).limit(free)).all()
        for job in queued:
            job.status, job.started_at = "running", utcnow()
            started.append(job.id)
    session.flush()
    return started


def release_expired(session: Session, max_deliveries: int) -> tuple[int, int]:
    """Units whose worker stopped renewing: claimable again (their outbox entry reset), or
    failed once delivered ``max_deliveries`` times. Returns (released, failed)."""
    now = utcnow()
    expired = session.scalars(
        select(JobUnit).join(Job, Job.id == JobUnit.job_id)
        .where(JobUnit.status == "running", JobUnit.lease_until < now, Job.status == "running")
        .with_for_update(skip_locked=True, of=JobUnit)).all()
    released = failed = 0
    for unit in expired:
        if unit.deliveries >= max_deliveries:
            _over_cap(unit, max_deliveries)
            failed += 1
            continue
        unit.status, unit.token, unit.lease_until, unit.dispatched_at = (
            "pending", None, None, None)
        released += 1
    session.flush()
    return released, failed


def to_dispatch(session: Session, limit: int = 500) -> list[JobUnit]:
    """Outbox entries: pending units of running jobs not yet handed to the broker, locked
    so that concurrent relays publish each once."""
    return list(session.scalars(
        select(JobUnit).join(Job, Job.id == JobUnit.job_id)
        .where(JobUnit.status == "pending", JobUnit.dispatched_at.is_(None),
               Job.status == "running")
        .order_by(Job.created_at, JobUnit.seq).limit(limit)
        .with_for_update(skip_locked=True, of=JobUnit)))


def stale_dispatched(session: Session, older_than_s: float) -> list[JobUnit]:
    """Pending units handed to the broker more than ``older_than_s`` ago and never claimed."""
    before = utcnow() - timedelta(seconds=older_than_s)
    return list(session.scalars(
        select(JobUnit).join(Job, Job.id == JobUnit.job_id)
        .where(JobUnit.status == "pending", JobUnit.dispatched_at < before,
               Job.status == "running")
        .with_for_update(skip_locked=True, of=JobUnit)))
