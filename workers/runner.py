"""Running one unit of a job, the same way under Celery and in the embedded local pool.

Claim (a DB row, under a lease) → load the job's prepared data (once per process) → run
``core.search.run_unit`` while a heartbeat thread renews the lease → store the record →
reduce the stage if it was the last unit. Every database step is its own short
transaction, retried with backoff on transient errors (a terminated connection, a
restarting server, a locked SQLite file); the unit itself never runs twice in one process
because of a DB error. An exception from the unit's own code fails the unit and its job
at once: the code is deterministic, so a redelivery would fail the same way.

Shutdown: a unit stopped by a ``BaseException`` — :class:`Interrupted` from
:meth:`UnitRunner.request_stop` (the local pool's SIGTERM handler), billiard's
``SystemExit`` in a Celery pool child that got SIGTERM, a ``KeyboardInterrupt`` — is
handed back (``lifecycle.release``): pending at once, its delivery refunded, instead of
``running`` until its lease expires. Except near the hard time limit: billiard stops a
unit that hit ``TRANSIENT_UNIT_TIME_LIMIT_S`` with SIGTERM too, and that delivery counts.
Log lines written while a unit runs carry its ``job_id`` and ``unit_id``.
"""

from __future__ import annotations

import contextvars
import ctypes
import logging
import os
import signal
import socket
import threading
import time
import traceback
from collections.abc import Callable

from api.db import in_transaction, make_engine, make_sessionmaker, read_only, retrying
from api.jobs import lifecycle
from api.jobs.prepared import PreparedCache
from api.jobs.reducer import advance
from api.observability.logs import bound
from api.settings import ServiceSettings
from api.storage import ArtifactStore
from core.search import JobSpec, Unit, run_unit

log = logging.getLogger("transient.worker")

#: called with (job id, what ``advance`` applied) after a reducer commits
AfterAdvance = Callable[[str, str], None]
#: a unit interrupted after this share of the hard time limit was stopped by the limit
TIME_LIMIT_SHARE = 0.9


#: seconds between two checks of a running unit's job: a cancel or delete stops it
#: within about this long (plus the C call in progress: numpy and scikit-learn calls are
#: not interrupted, the Python loops around them over seeds and mining iterations are)
STOP_CHECK_S = 1.0


class JobStopped(BaseException):
    """Raised into a running unit by its :class:`Heartbeat` when the unit's job is no
    longer running (cancelled, deleted, failed) or the claim is lost: the unit stops, and
    its worker takes the next one. A BaseException, so that no ``except Exception`` in the
    unit's own code swallows it."""


class Interrupted(SystemExit):
    """Raised into a running unit by :meth:`UnitRunner.request_stop`: the process is
    shutting down; the unit is handed back, and the process exits (code 128 + signal)."""


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def bookkeeping_engine(url: str):
    """The engine of a unit runner, tuned for many tiny transactions per unit.

    No pre-ping: a connection the server dropped fails its first statement, and every
    transaction here is retried (``in_transaction``); a ping would cost one more round trip
    per transaction. On PostgreSQL, ``synchronous_commit = off`` for these sessions only:
    a commit returns before its WAL is flushed, and a server crash can lose the last few
    milliseconds of them — which this protocol survives by design (a lost claim leaves the
    unit claimable, a lost record lets its lease expire and the unit run again with the
    same record). Stage transitions and registered versions are made durable by the reducer
    (``SET LOCAL synchronous_commit = on``), as are all the API's own transactions.
    """
    from sqlalchemy import event

    engine = make_engine(url, pool_pre_ping=False)
    if engine.dialect.name == "postgresql":
        @event.listens_for(engine, "connect")
        def _relaxed(dbapi_connection, _record) -> None:
            with dbapi_connection.cursor() as cursor:
                cursor.execute("SET synchronous_commit = off")
            dbapi_connection.commit()
    return engine


class Heartbeat:
    """Renews a claim's lease every ``lease_s / 3`` while the unit runs, and every
    :data:`STOP_CHECK_S` reads its job's status: once the job is no longer running (or the
    lease is lost), :class:`JobStopped` is raised into the thread running the unit, so a
    cancel or delete frees the worker within seconds in either executor."""

    def __init__(self, runner: UnitRunner, claim: lifecycle.Claim) -> None:
        self.runner, self.claim = runner, claim
        self._stop = threading.Event()
        self._unit_thread = threading.get_ident()
        self._interrupting = threading.Lock()
        self._ended = False
        # in the unit's context, so that its log lines carry the job and unit ids
        self._thread = threading.Thread(target=contextvars.copy_context().run,
                                        args=(self._beat,), daemon=True, name="heartbeat")

    def _beat(self) -> None:
        lease_s = self.runner.settings.lease_s
        renew_at = time.monotonic() + lease_s / 3
        while not self._stop.wait(min(STOP_CHECK_S, lease_s / 3)):
            if time.monotonic() >= renew_at:
                renew_at += lease_s / 3
                held = self._renew(lease_s)
            else:
                held = self._job_running()
            if held is False:
                log.info("unit %s: its job stopped or its lease was lost; stopping it",
                         self.claim.unit_id)
                self._interrupt()
                return

    def _renew(self, lease_s: float) -> bool | None:
        try:
            return in_transaction(self.runner.sessions,
                                  lambda s: lifecycle.renew(s, self.claim, lease_s),
                                  attempts=3)
        except Exception as exc:  # the lease may lapse; the unit is then run again
            log.warning("lease renewal of %s failed: %s", self.claim.unit_id, exc)
            return None

    def _job_running(self) -> bool | None:
        try:
            with read_only(self.runner.sessions) as s:
                return lifecycle.job_running(s, self.claim.job_id)
        except Exception:  # unknown: the next renewal tells
            return None

    def _interrupt(self) -> None:
        """Raise :class:`JobStopped` in the unit's thread, unless the unit has ended."""
        with self._interrupting:
            if not self._ended:
                ctypes.pythonapi.PyThreadState_SetAsyncExc(
                    ctypes.c_ulong(self._unit_thread), ctypes.py_object(JobStopped))

    def __enter__(self) -> Heartbeat:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        with self._interrupting:
            self._ended = True
        self._stop.set()
        self._thread.join()


class UnitRunner:
    """Claims and runs units for one process; its engine is made in that process."""

    def __init__(self, settings: ServiceSettings, after_advance: AfterAdvance | None = None,
                 name: str | None = None) -> None:
        self.settings = settings
        self.after_advance = after_advance
        self.name = name or worker_name()
        self.engine = bookkeeping_engine(settings.effective_database_url)
        self.sessions = make_sessionmaker(self.engine)
        self.store = ArtifactStore(settings.effective_artifacts_dir)
        self.cache = PreparedCache(self.store)
        self.units_run = 0
        #: units stopped because their job stopped while they ran (``JobStopped``)
        self.units_stopped = 0
        #: set by :meth:`request_stop`: claim nothing more
        self.stopping = False
        self._running: lifecycle.Claim | None = None  # a unit that an interrupt may stop
        self._interrupted = False

    def close(self) -> None:
        self.engine.dispose()

    def claim(self, unit_id: str | None = None) -> lifecycle.Claim | None:
        s = self.settings
        return in_transaction(self.sessions, lambda session: lifecycle.claim(
            session, worker=self.name, lease_s=s.lease_s, max_deliveries=s.max_deliveries,
            unit_id=unit_id))

    def execute(self, unit_id: str | None = None) -> bool:
        """Claim ``unit_id`` (or the next claimable unit) and run it; False if none (or
        this runner is stopping)."""
        if self.stopping:
            return False
        claim = self.claim(unit_id)
        if claim is None:
            return False
        with bound(job_id=claim.job_id, unit_id=claim.unit_id):
            self._run(claim)
        return True

    def _run(self, claim: lifecycle.Claim) -> None:
        start = time.perf_counter()
        try:
            self._running = claim
            if self.stopping:  # the stop request came while the claim was committing
                raise Interrupted(0)
            data = self.cache.get(claim.prepared_sha256)
            with Heartbeat(self, claim):
                record = run_unit(JobSpec.from_dict(claim.spec), data,
                                  Unit.from_dict(claim.unit))
            self._running = None
        except JobStopped:
            self._running = None
            self.units_stopped += 1
            log.info("unit %s:%s stopped after %.2f s: its job is no longer running",
                     claim.stage, claim.key, time.perf_counter() - start)
            try:  # pending again (its job ended: never claimed); else its lease expires
                in_transaction(self.sessions, lambda s: lifecycle.release(s, claim))
            except Exception as exc:
                log.warning("unit %s:%s not handed back: %s", claim.stage, claim.key, exc)
            return
        except Exception as exc:
            self._running = None
            reason = (f"unit {claim.stage}:{claim.key} raised {type(exc).__name__}: {exc}\n"
                      + "".join(traceback.format_exception(exc)[-3:]))
            log.error("%s", reason)
            in_transaction(self.sessions, lambda s: lifecycle.fail_claim(s, claim, reason))
            return
        except BaseException as exc:  # a shutdown: hand the unit back, then go on exiting
            self._running = None
            self.hand_back(claim, time.perf_counter() - start, exc)
            raise
        seconds = time.perf_counter() - start
        try:
            unfinished = in_transaction(self.sessions,
                                        lambda s: lifecycle.record(s, claim, record, seconds))
        except Exception:
            raise
        except BaseException as exc:  # stopped while recording: the transaction rolled back
            self.hand_back(claim, seconds, exc)  # (or committed: then this changes nothing)
            raise
        self.units_run += 1
        log.debug("unit %s:%s done in %.3f s", claim.stage, claim.key, seconds)
        if unfinished == 0:  # the stage's last record: reduce it (the supervisor would too)
            self.reduce(claim.job_id)

    def hand_back(self, claim: lifecycle.Claim, ran_s: float, why: BaseException) -> None:
        """Release ``claim`` after ``why`` stopped its unit (see the module's docstring).
        A failure here only leaves the unit to its lease, as before."""
        refund = ran_s < TIME_LIMIT_SHARE * self.settings.unit_time_limit_s
        try:
            released = in_transaction(
                self.sessions, lambda s: lifecycle.release(s, claim, refund=refund),
                attempts=2, first_delay_s=0.05)
        except Exception as exc:
            log.warning("unit %s:%s not handed back (its lease will expire): %s",
                        claim.stage, claim.key, exc)
            return
        if released:
            log.warning("unit %s:%s handed back after %.2f s (%s)%s", claim.stage, claim.key,
                        ran_s, type(why).__name__,
                        "" if refund else "; at the time limit, its delivery counts")

    def request_stop(self, signum: int = signal.SIGTERM) -> None:
        """Stop this runner, from a signal handler in the thread that runs its units:
        a unit in progress is interrupted (:class:`Interrupted` is raised into it, once)
        and handed back; otherwise nothing more is claimed."""
        self.stopping = True
        if self._running is not None and not self._interrupted:
            self._interrupted = True
            raise Interrupted(128 + signum)

    def reduce(self, job_id: str) -> str | None:
        """Move the job on if its stage is complete (``advance`` runs its own
        transactions; it is retried as a whole)."""
        with bound(job_id=job_id):
            applied = retrying(lambda: advance(self.sessions, self.store, self.cache.get,
                                               job_id))
        if applied is not None:
            log.info("job %s: %s", job_id, applied)
            if self.after_advance is not None:
                self.after_advance(job_id, applied)
        return applied

