"""The supervisor loop of ``transient serve``: what no single unit's worker can do.

Each tick, in short transactions: start queued jobs while their workspace has room; make
units whose lease expired claimable again (or fail them at the delivery cap); fail jobs
with a failed unit; reduce a stage whose reducer died after its last record (a stage
complete for longer than ``STALL_S``); and, in the distributed mode, relay the outbox to
the broker and re-publish messages the broker lost. Several supervisors (API replicas) may
run at once: every step locks what it changes or is idempotent.
"""

from __future__ import annotations

import logging
import threading
from datetime import timedelta

from sqlalchemy import func, select

from api.db import Job, JobUnit, in_transaction, read_only
from api.db.models import utcnow
from api.jobs import lifecycle
from api.settings import ServiceSettings

from .runner import UnitRunner

log = logging.getLogger("transient.supervisor")

#: how long a complete stage may wait for its own reducer before the supervisor reduces it
STALL_S = 5.0


class Supervisor:
    def __init__(self, settings: ServiceSettings, publisher=None) -> None:
        self.settings = settings
        self.publisher = publisher
        self.runner = UnitRunner(settings, name="supervisor")
        self.sessions = self.runner.sessions
        self.wake = threading.Event()

    def tick(self) -> None:
        s = self.settings
        in_transaction(self.sessions, lambda x: lifecycle.promote_queued(x, s.max_running_jobs))
        released, failed = in_transaction(
            self.sessions, lambda x: lifecycle.release_expired(x, s.max_deliveries))
        if released or failed:
            log.warning("leases expired: %d unit(s) released, %d over the delivery cap",
                        released, failed)
        in_transaction(self.sessions, lifecycle.fail_jobs_of_failed_units)
        for job_id in self.stalled():
            self.runner.reduce(job_id)
        if self.publisher is not None:
            from .dispatch import dispatch, redispatch_lost

            redispatch_lost(self.sessions, self.publisher, s.redispatch_after_s)
            dispatch(self.sessions, self.publisher)

    def stalled(self) -> list[str]:
        """Running jobs whose current stage has been complete for more than ``STALL_S``,
        and any whose current stage has no unit at all (a job that reached an empty stage
        before ``next_stage`` passed over empty stages: nothing would ever reduce it)."""
        before = utcnow() - timedelta(seconds=STALL_S)
        with read_only(self.sessions) as session:
            rows = session.execute(
                select(Job.id, func.count(JobUnit.id),
                       func.count(JobUnit.id).filter(JobUnit.status == "done"),
                       func.max(JobUnit.finished_at))
                .outerjoin(JobUnit, (JobUnit.job_id == Job.id) & (JobUnit.stage == Job.stage))
                .where(Job.status == "running").group_by(Job.id)).all()
        return [job_id for job_id, total, done, last in rows
                if total == done and (total == 0 or (last is not None and last < before))]

    def run(self, stop: threading.Event) -> None:
        """Tick every ``relay_interval_s`` (or when woken) until ``stop`` is set."""
        while not stop.is_set():
            try:
                self.tick()
            except Exception:  # the database or broker is away: try again next tick
                log.exception("supervisor tick failed")
            self.wake.wait(self.settings.relay_interval_s)
            self.wake.clear()
        self.runner.close()
