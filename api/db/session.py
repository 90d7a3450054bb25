"""Engines, sessions and the transaction boundary.

SQLite (embedded mode) gets, on every new DBAPI connection: WAL journal, foreign keys
on, a busy timeout, and ``BEGIN IMMEDIATE`` for every transaction. The last one is
SQLAlchemy's documented recipe for taking over transaction control from the ``sqlite3``
driver (SQLAlchemy 2.1 docs, "Enabling Non-Legacy SQLite Transactional Modes": set the
DBAPI connection's ``isolation_level`` to ``None`` so the driver never emits its own
``BEGIN``, and emit ``BEGIN`` from the ``ConnectionEvents.begin`` hook; the driver still
issues ``COMMIT``/``ROLLBACK`` correctly). Taking the write lock at ``BEGIN`` means a
transaction that reads and then writes never fails with "database is locked" on
the lock upgrade (a deferred transaction's upgrade in WAL mode fails at once,
ignoring the busy timeout); writers queue on the busy timeout instead.
A plain :func:`transaction` takes the lock even if it only reads; use :func:`read_only`
for pure reads (a deferred ``BEGIN``: in WAL mode readers and the writer do not block
each other).

PostgreSQL goes through psycopg 3 (``postgresql+psycopg://``) with ``pool_pre_ping``.

Services never commit: the request or task boundary does, with :func:`transaction`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeVar

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import URL, make_url
from sqlalchemy.exc import InterfaceError, OperationalError
from sqlalchemy.orm import Session, sessionmaker

from api.settings import normalise_database_url

T = TypeVar("T")
_log = logging.getLogger(__name__)

#: how long a SQLite writer waits for another one before "database is locked"
SQLITE_BUSY_TIMEOUT_S = 30.0


def _normalise(url: str | URL) -> URL:
    if isinstance(url, str):
        url = normalise_database_url(url)
    return make_url(url)


def make_engine(
    url: str | URL, *, busy_timeout_s: float = SQLITE_BUSY_TIMEOUT_S, **kwargs: Any
) -> Engine:
    """An engine for ``url`` (SQLite or PostgreSQL), configured as described above.

    For a SQLite file the parent directory is created. ``kwargs`` go to
    :func:`sqlalchemy.create_engine`.
    """
    url = _normalise(url)
    if url.get_backend_name() == "sqlite":
        return _sqlite_engine(url, busy_timeout_s, **kwargs)
    kwargs.setdefault("pool_pre_ping", True)
    return create_engine(url, **kwargs)


def _sqlite_engine(url: URL, busy_timeout_s: float, **kwargs: Any) -> Engine:
    database = url.database or ""
    in_memory = database in ("", ":memory:") or database.startswith("file::memory:")
    if not in_memory and not url.query.get("uri"):
        Path(database).expanduser().parent.mkdir(parents=True, exist_ok=True)
    connect_args = {"timeout": busy_timeout_s, **kwargs.pop("connect_args", {})}
    engine = create_engine(url, connect_args=connect_args, **kwargs)
    busy_ms = int(busy_timeout_s * 1000)

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        # No driver-emitted BEGIN at all: the "begin" hook below emits BEGIN IMMEDIATE.
        # (Setting this first also keeps the PRAGMAs out of any transaction, where
        # journal_mode and foreign_keys would be silently ignored.)
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        try:
            cursor.execute(f"PRAGMA busy_timeout = {busy_ms}")
            if not in_memory:
                cursor.execute("PRAGMA journal_mode = WAL")
            cursor.execute("PRAGMA foreign_keys = ON")
        finally:
            cursor.close()

    event.listen(engine, "begin", _begin_immediate)
    return engine


#: execution option that makes SQLite begin a deferred (read) transaction instead
READ_ONLY = "transient_read_only"


def _begin_immediate(connection: Any) -> None:
    if connection.get_execution_options().get(READ_ONLY):
        connection.exec_driver_sql("BEGIN DEFERRED")  # WAL: readers never block writers
    else:
        connection.exec_driver_sql("BEGIN IMMEDIATE")


def emits_begin_immediate(engine: Engine) -> bool:
    """Whether ``engine`` came from :func:`make_engine` for SQLite (so its DDL is
    transactional: SQLAlchemy, not the driver, emits ``BEGIN``)."""
    return event.contains(engine, "begin", _begin_immediate)


def make_sessionmaker(engine: Engine) -> sessionmaker[Session]:
    """Sessions bound to ``engine``; objects stay readable after commit (no expiry)."""
    return sessionmaker(bind=engine, expire_on_commit=False)


@contextmanager
def transaction(sessions: sessionmaker[Session]) -> Iterator[Session]:
    """One unit of work: a session that commits on success and rolls back on error.

    Use it at the request or task boundary; code inside only adds, flushes and queries.
    """
    with sessions() as session:
        try:
            yield session
        except BaseException:
            session.rollback()
            raise
        else:
            session.commit()


@contextmanager
def read_only(sessions: sessionmaker[Session]) -> Iterator[Session]:
    """A session for reads only: always rolled back at the end, never committed.

    On SQLite it begins a deferred transaction (no write lock), so it neither waits for
    nor blocks writers; do not write in it (changes are discarded). Elsewhere it is an
    ordinary transaction that is rolled back.
    """
    with sessions() as session:
        session.connection(execution_options={READ_ONLY: True})
        try:
            yield session
        finally:
            session.rollback()


#: errors after which a transaction is worth running again: a dropped or terminated
#: connection, a restarting server, SQLite's "database is locked", a deadlock victim
TRANSIENT_ERRORS = (OperationalError, InterfaceError)


def retrying(work: Callable[[], T], *, attempts: int = 8, first_delay_s: float = 0.1,
             max_delay_s: float = 5.0, log: logging.Logger | None = None) -> T:
    """Run ``work`` (one whole transaction) again after a transient database error, with
    exponential backoff; the last error is raised after ``attempts`` tries."""
    delay = first_delay_s
    for attempt in range(1, attempts + 1):
        try:
            return work()
        except TRANSIENT_ERRORS as exc:
            if attempt == attempts:
                raise
            (log or _log).warning("database error (attempt %d/%d), retrying in %.1f s: %s",
                                  attempt, attempts, delay, str(exc).splitlines()[0])
            time.sleep(delay)
            delay = min(delay * 2, max_delay_s)
    raise AssertionError("unreachable")  # pragma: no cover


def in_transaction(sessions: sessionmaker[Session], work: Callable[[Session], T], **kw: Any) -> T:
    """``work(session)`` in its own :func:`transaction`, retried on transient errors."""

    def once() -> T:
        with transaction(sessions) as session:
            return work(session)

    return retrying(once, **kw)
