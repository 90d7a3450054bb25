"""Alembic environment for Transient.

The database comes from, in order: ``config.attributes["connection"]`` (an open
SQLAlchemy connection, as :mod:`api.db.migrate` passes), ``config.attributes["url"]``,
``-x url=...`` on the alembic command line, ``sqlalchemy.url`` in the ini file, and
finally the service settings (``TRANSIENT_DATABASE_URL`` or the SQLite file under
``TRANSIENT_DATA_DIR``).

SQLite specifics: batch mode (``render_as_batch``) for ALTERs; the whole upgrade runs in
one ``BEGIN IMMEDIATE`` transaction (transactional DDL, because :func:`make_engine`
emits ``BEGIN`` itself), so concurrent starts serialise; and foreign keys are switched
off for the run and checked with ``PRAGMA foreign_key_check`` before the commit, because
a batch "move and copy" drops and re-creates a table, and with foreign keys on, dropping
a parent table would cascade-delete its children's rows. On PostgreSQL, a transaction
advisory lock serialises concurrent upgrades (several replicas starting at once).
"""

from __future__ import annotations

import logging
from logging.config import fileConfig
from typing import Any

from alembic import context
from sqlalchemy import Connection

from api.db.models import Base, UTCDateTime
from api.db.session import emits_begin_immediate, make_engine

config = context.config
log = logging.getLogger("alembic.env")

if config.config_file_name is not None and config.get_section("loggers") is not None:
    fileConfig(config.config_file_name, disable_existing_loggers=False)

target_metadata = Base.metadata

#: pg_advisory_xact_lock key, an arbitrary constant that names "Transient migrations"
PG_LOCK_KEY = 0x3A5F_7C21_9E04_B16D


def render_item(type_: str, obj: Any, autogen_context: Any) -> str | bool:
    """Autogenerate writes UTCDateTime as its stored type, so revisions need no app code."""
    if type_ == "type" and isinstance(obj, UTCDateTime):
        return "sa.DateTime(timezone=True)"
    return False


def database_url() -> str:
    url = config.attributes.get("url") or context.get_x_argument(as_dictionary=True).get("url")
    url = url or config.get_main_option("sqlalchemy.url")
    if url:
        return str(url)
    from api.settings import load_settings

    return load_settings().effective_database_url


def run_migrations_offline() -> None:
    url = database_url()
    context.configure(
        url=url,
        target_metadata=target_metadata,
        literal_binds=True,
        dialect_opts={"paramstyle": "named"},
        render_as_batch=url.startswith("sqlite"),
        compare_type=True,
        render_item=render_item,
    )
    with context.begin_transaction():
        context.run_migrations()


def run_on(connection: Connection) -> None:
    sqlite = connection.dialect.name == "sqlite"
    options: dict[str, Any] = {}
    driver = None
    if sqlite:
        # Only a connection that emits its own BEGIN has transactional DDL on SQLite.
        options["transactional_ddl"] = emits_begin_immediate(connection.engine)
        if not connection.in_transaction():  # PRAGMA foreign_keys is a no-op inside one
            driver = connection.connection.driver_connection
            driver.execute("PRAGMA foreign_keys = OFF")
    try:
        context.configure(
            connection=connection,
            target_metadata=target_metadata,
            render_as_batch=sqlite,
            compare_type=True,
            render_item=render_item,
            **options,
        )
        with context.begin_transaction():
            if connection.dialect.name == "postgresql":
                connection.exec_driver_sql(f"SELECT pg_advisory_xact_lock({PG_LOCK_KEY})")
            context.run_migrations()
            if sqlite:
                broken = connection.exec_driver_sql("PRAGMA foreign_key_check").all()
                if broken:
                    raise RuntimeError(f"migration left dangling foreign keys: {broken[:5]}")
    finally:
        if driver is not None:
            if connection.in_transaction():
                connection.rollback()
            driver.execute("PRAGMA foreign_keys = ON")


def run_migrations_online() -> None:
    connection = config.attributes.get("connection")
    if connection is not None:
        run_on(connection)
        return
    engine = make_engine(database_url())
    try:
        with engine.connect() as connection:
            run_on(connection)
    finally:
        engine.dispose()


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
