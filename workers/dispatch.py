"""The outbox relay: pending units of running jobs that were never handed to the broker
are published after their commit, and marked so; units whose messages were lost (Redis
keeps nothing on disk, so a restart empties its queue) are published again."""

from __future__ import annotations

import logging

from sqlalchemy import update
from sqlalchemy.orm import Session, sessionmaker

from api.db import JobUnit, in_transaction
from api.db.models import utcnow
from api.jobs import lifecycle

from .celery_app import QUEUE, RUN_UNIT

log = logging.getLogger("transient.dispatch")


class CeleryPublisher:
    """Sends unit ids to the queue; never blocks long when the broker is down."""

    def __init__(self, app) -> None:
        self.app = app

    def publish(self, unit_ids: list[str]) -> list[str]:
        """The ids actually sent (a prefix of ``unit_ids`` if the broker fails midway)."""
        sent: list[str] = []
        try:
            with self.app.producer_or_acquire() as producer:
                for unit_id in unit_ids:
                    self.app.send_task(RUN_UNIT, args=[unit_id], task_id=unit_id, queue=QUEUE,
                                       producer=producer, retry=False)
                    sent.append(unit_id)
        except Exception as exc:  # the broker is down: the outbox keeps the rest
            log.warning("broker unavailable after %d of %d units: %s", len(sent),
                        len(unit_ids), exc)
        return sent

    def queue_length(self) -> int | None:
        """Messages waiting in the queue, or None if the broker cannot be asked."""
        try:
            with self.app.connection_for_read() as connection:
                # the Redis transport keeps a queue as a list under its name
                return int(connection.default_channel.client.llen(QUEUE))
        except Exception as exc:
            log.warning("cannot read the queue length: %s", exc)
            return None

    def revoke(self, unit_ids: list[str]) -> None:
        """A hint only: the job's status is what keeps its units from starting."""
        try:
            if unit_ids:
                self.app.control.revoke(unit_ids)
        except Exception as exc:
            log.warning("revocation hint not sent: %s", exc)


def dispatch(sessions: sessionmaker[Session], publisher: CeleryPublisher, *,
             batch: int = 500, quiet: bool = False) -> int:
    """Publish every outbox entry; returns how many were sent.

    Entries are marked dispatched and committed *before* their messages go out: a worker
    may take a message at once, and must find its unit unlocked and committed. Entries
    whose message could not be sent are unmarked; a crash between the two steps leaves
    marked entries without messages, which :func:`redispatch_lost` finds.
    """
    total = 0
    try:
        while True:
            ids = in_transaction(sessions, lambda s: _mark(s, batch))
            sent = set(publisher.publish(ids)) if ids else set()
            unsent = [i for i in ids if i not in sent]
            if unsent:
                in_transaction(sessions, lambda s, unsent=unsent: _unmark(s, unsent))
            total += len(sent)
            if len(ids) < batch or unsent:
                return total
    except Exception as exc:
        if not quiet:
            raise
        log.warning("dispatch deferred to the relay: %s", exc)
        return total


def _mark(session: Session, batch: int) -> list[str]:
    units = lifecycle.to_dispatch(session, batch)
    now = utcnow()
    for unit in units:
        unit.dispatched_at = now
    return [u.id for u in units]


def _unmark(session: Session, unit_ids: list[str]) -> None:
    session.execute(update(JobUnit).where(JobUnit.id.in_(unit_ids),
                                          JobUnit.status == "pending")
                    .values(dispatched_at=None))


def redispatch_lost(sessions: sessionmaker[Session], publisher: CeleryPublisher,
                    older_than_s: float) -> int:
    """Reset the outbox entries of units dispatched long ago and never claimed when the
    queue holds fewer than half as many messages as there are such units: the broker lost
    them (a partial loss is caught once the queue has drained below that)."""
    waiting = publisher.queue_length()
    if waiting is None:
        return 0

    def reset(session: Session) -> int:
        stale = lifecycle.stale_dispatched(session, older_than_s)
        # Normally every stale unit's message is still queued (only the few a worker has
        # just taken are not); a broker that restarted holds none of them.
        if not stale or waiting >= len(stale) / 2:
            return 0
        for unit in stale:
            unit.dispatched_at = None
        return len(stale)

    reset_count = in_transaction(sessions, reset)
    if reset_count:
        log.warning("%d unit message(s) lost by the broker (queue holds %d); dispatching "
                    "them again", reset_count, waiting)
    return reset_count
