"""Database fixtures: real SQLite files and real PostgreSQL databases, no mocks.

PostgreSQL is the server at 127.0.0.1:5432 (trust auth; user ``postgres`` or ``root``;
``TRANSIENT_TEST_POSTGRES_URL`` overrides the admin URL). Each database a test gets is
created with a unique name and dropped afterwards. If the server cannot be reached, the
PostgreSQL cases FAIL (they are never skipped).

Fixtures:

- ``database_url`` (function scope, params ``sqlite``/``postgresql``): a fresh, empty
  database for each test; nothing migrated.
- ``migrated_url`` (module scope, same params): one database per test module, upgraded
  to head; tests in a module share it, so use unique names.
- ``engine`` / ``sessions`` (module scope): an engine (``api.db.make_engine``) and a
  sessionmaker on ``migrated_url``.
- ``postgres_databases`` (session scope): a factory ``create() -> url``, for tests that
  need more PostgreSQL databases.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from pathlib import Path

import psycopg
import pytest
from psycopg import sql
from sqlalchemy import Engine
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

from api.db import make_engine, make_sessionmaker, migrate

PG_HOST, PG_PORT, PG_ADMIN_DB = "127.0.0.1", 5432, "test"
PG_USERS = ("postgres", "root")
BACKENDS = ("sqlite", "postgresql")


def _admin_candidates() -> list[str]:
    override = os.environ.get("TRANSIENT_TEST_POSTGRES_URL")
    if override:
        return [override]
    return [f"postgresql://{user}@{PG_HOST}:{PG_PORT}/{PG_ADMIN_DB}" for user in PG_USERS]


class PostgresDatabases:
    """Creates uniquely named scratch databases and drops them (with FORCE) at the end."""

    def __init__(self, admin_url: str) -> None:
        self.admin_url = admin_url
        self.created: list[str] = []

    def _admin(self) -> psycopg.Connection:
        return psycopg.connect(self.admin_url, autocommit=True, connect_timeout=10)

    def create(self) -> str:
        name = f"transient_test_{uuid.uuid4().hex[:16]}"
        with self._admin() as conn:
            conn.execute(sql.SQL("CREATE DATABASE {}").format(sql.Identifier(name)))
        self.created.append(name)
        url = make_url(self.admin_url).set(drivername="postgresql+psycopg", database=name)
        return url.render_as_string(hide_password=False)

    def drop(self, url: str) -> None:
        name = make_url(url).database
        with self._admin() as conn:
            conn.execute(sql.SQL("DROP DATABASE IF EXISTS {} WITH (FORCE)").format(
                sql.Identifier(name)))
        if name in self.created:
            self.created.remove(name)

    def drop_all(self) -> None:
        for name in list(self.created):
            self.drop(f"postgresql://x/{name}")


@pytest.fixture(scope="session")
def postgres_admin_url() -> str:
    """A URL of the admin database on the test server; fails (never skips) if unreachable."""
    errors = []
    for url in _admin_candidates():
        try:
            with psycopg.connect(url, connect_timeout=5) as conn:
                row = conn.execute("SELECT rolsuper OR rolcreatedb FROM pg_roles "
                                   "WHERE rolname = current_user").fetchone()
        except psycopg.Error as exc:
            errors.append(f"{make_url(url).render_as_string()}: {str(exc).strip()}")
            continue
        if row and row[0]:
            return url
        errors.append(f"{url}: the role may not create databases")
    pytest.fail("PostgreSQL is required for these tests and is not usable: "
                + "; ".join(errors), pytrace=False)


@pytest.fixture(scope="session")
def postgres_databases(postgres_admin_url) -> Iterator[PostgresDatabases]:
    databases = PostgresDatabases(postgres_admin_url)
    try:
        yield databases
    finally:
        databases.drop_all()


def _sqlite_url(directory: Path) -> str:
    return f"sqlite:///{directory / 'transient.db'}"


@pytest.fixture(params=BACKENDS)
def database_url(request, tmp_path) -> Iterator[str]:
    """A fresh, empty database of each kind, for one test."""
    if request.param == "sqlite":
        yield _sqlite_url(tmp_path)
        return
    databases: PostgresDatabases = request.getfixturevalue("postgres_databases")
    url = databases.create()
    try:
        yield url
    finally:
        databases.drop(url)


@pytest.fixture(scope="module", params=BACKENDS)
def migrated_url(request, tmp_path_factory) -> Iterator[str]:
    """One database of each kind per test module, upgraded to head."""
    if request.param == "sqlite":
        url = _sqlite_url(tmp_path_factory.mktemp("db"))
        migrate.upgrade(url)
        yield url
        return
    databases: PostgresDatabases = request.getfixturevalue("postgres_databases")
    url = databases.create()
    try:
        migrate.upgrade(url)
        yield url
    finally:
        databases.drop(url)


@pytest.fixture(scope="module")
def engine(migrated_url) -> Iterator[Engine]:
    engine = make_engine(migrated_url)
    try:
        yield engine
    finally:
        engine.dispose()


@pytest.fixture(scope="module")
def sessions(engine) -> sessionmaker[Session]:
    return make_sessionmaker(engine)


@pytest.fixture
def clean_env(monkeypatch) -> dict[str, str]:
    """The process environment without any TRANSIENT_* variable (also for subprocesses)."""
    for name in list(os.environ):
        if name.upper().startswith("TRANSIENT_"):
            monkeypatch.delenv(name)
    return dict(os.environ)


@pytest.fixture
def service(database_url, tmp_path):
    """A migrated database, the app, and two workspaces with their keys (a, b)."""
    from fastapi.testclient import TestClient

    from api.app import create_app
    from api.db import make_sessionmaker, transaction
    from api.db.migrate import upgrade
    from api.keys import create_workspace_with_key
    from api.settings import ServiceSettings

    upgrade(database_url)
    settings = ServiceSettings(data_dir=tmp_path, database_url=database_url,
                               max_upload_bytes=2_000_000)
    app = create_app(settings)
    with transaction(make_sessionmaker(app.state.engine)) as s:
        _, key_a = create_workspace_with_key(s, "alpha")
        _, key_b = create_workspace_with_key(s, "beta")
    client = TestClient(app)
    yield app, client, {"Authorization": f"Bearer {key_a}"}, {"Authorization": f"Bearer {key_b}"}
    client.close()
    app.state.engine.dispose()
