"""Alembic on empty databases of each kind: head matches the models, round trips work."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect

from api.db import Base, make_engine, migrate
from api.db.session import READ_ONLY

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
TABLES = {"workspaces", "api_keys", "datasets", "recordings", "jobs", "job_units", "models",
          "model_versions", "model_aliases", "webhook_deliveries"}


def differences(url: str) -> list:
    """Alembic's autogenerate comparison of the database with the models."""
    engine = make_engine(url)
    try:
        with engine.connect() as conn:
            context = MigrationContext.configure(conn, opts={
                "compare_type": True, "render_as_batch": conn.dialect.name == "sqlite"})
            return compare_metadata(context, Base.metadata)
    finally:
        engine.dispose()


def tables(url: str) -> set[str]:
    engine = make_engine(url)
    try:
        with engine.connect() as conn:
            return set(inspect(conn).get_table_names())
    finally:
        engine.dispose()


def test_the_models_define_the_expected_tables():
    assert set(Base.metadata.tables) == TABLES


def test_upgrade_head_on_an_empty_database_matches_the_models(database_url):
    assert migrate.current(database_url) is None
    migrate.upgrade(database_url)
    assert migrate.current(database_url) == migrate.head() == "0008"
    assert tables(database_url) == TABLES | {"alembic_version"}
    assert differences(database_url) == []
    migrate.upgrade(database_url)  # idempotent
    assert migrate.current(database_url) == migrate.head()


def test_downgrade_to_base_and_upgrade_again(database_url):
    migrate.upgrade(database_url)
    migrate.downgrade(database_url, "base")
    assert migrate.current(database_url) is None
    assert tables(database_url) == {"alembic_version"}
    migrate.upgrade(database_url)
    assert migrate.current(database_url) == migrate.head()
    assert differences(database_url) == []


def test_migrations_do_not_depend_on_the_working_directory(tmp_path, monkeypatch):
    location = migrate.script_location()
    assert location.is_absolute() and (location / "env.py").is_file()
    assert location == REPO / "migrations"
    monkeypatch.chdir(tmp_path)
    url = f"sqlite:///{tmp_path}/elsewhere.db"
    migrate.upgrade(url)
    assert migrate.current(url) == migrate.head()


def test_sqlite_upgrade_restores_foreign_keys_on_the_callers_connection(tmp_path):
    """env.py turns foreign keys off for the run (batch migrations re-create tables) and
    must turn them back on: the connection goes back to the engine's pool."""
    engine = make_engine(f"sqlite:///{tmp_path}/fk.db", pool_size=1, max_overflow=0)
    try:
        migrate.upgrade(engine)
        migrate.downgrade(engine, "base")
        migrate.upgrade(engine)
        with engine.connect() as conn:
            conn = conn.execution_options(**{READ_ONLY: True})
            assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    finally:
        engine.dispose()


def test_the_alembic_command_line_from_the_repository_root(database_url, clean_env):
    """`alembic upgrade head` with the repository's alembic.ini, then `alembic check`
    (autogenerate finds no new operations)."""
    def alembic(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([str(BIN / "alembic"), "-x", f"url={database_url}", *args],
                              cwd=REPO, env=clean_env, capture_output=True, text=True,
                              timeout=120)

    done = alembic("upgrade", "head")
    assert done.returncode == 0, done.stderr
    assert migrate.current(database_url) == migrate.head()
    done = alembic("check")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "No new upgrade operations detected" in done.stdout + done.stderr


def test_alembic_reads_the_database_from_the_service_settings(tmp_path, clean_env):
    env = {**clean_env, "TRANSIENT_DATA_DIR": str(tmp_path / "data")}
    done = subprocess.run([str(BIN / "alembic"), "upgrade", "head"], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert migrate.current(f"sqlite:///{tmp_path}/data/transient.db") == migrate.head()


@pytest.mark.parametrize("how", ["option", "environment"])
def test_transient_db_upgrade_honours_the_data_dir(tmp_path, clean_env, how):
    data = tmp_path / "store"
    args, env = ["db", "upgrade"], dict(clean_env)
    if how == "option":
        args += ["--data-dir", str(data)]
    else:
        env["TRANSIENT_DATA_DIR"] = str(data)
    transient = [str(BIN / "transient"), *args]
    done = subprocess.run(transient, cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"to revision {migrate.head()}" in done.stderr
    url = f"sqlite:///{data}/transient.db"
    assert migrate.current(url) == migrate.head() and differences(url) == []
    again = subprocess.run(transient, cwd=tmp_path, env=env, capture_output=True, text=True,
                           timeout=120)
    assert again.returncode == 0 and "already" in again.stderr


def test_transient_db_upgrade_with_a_database_url(database_url, clean_env, tmp_path):
    env = {**clean_env, "TRANSIENT_DATABASE_URL": database_url}
    done = subprocess.run([str(BIN / "transient"), "db", "upgrade"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert migrate.current(database_url) == migrate.head()
    assert not (tmp_path / "transient-data").exists()  # the data dir is not touched


BATCH_REVISION = '''
import sqlalchemy as sa
from alembic import op

revision, down_revision, branch_labels, depends_on = "0002", "0001", None, None


def upgrade():
    with op.batch_alter_table("workspaces", recreate="always") as batch:
        batch.add_column(sa.Column("note", sa.String(20), nullable=True))


def downgrade():
    with op.batch_alter_table("workspaces", recreate="always") as batch:
        batch.drop_column("note")
'''


def test_a_batch_migration_of_a_parent_table_keeps_the_children_on_sqlite(tmp_path):
    """SQLite batch mode re-creates the table; with foreign keys on, dropping the old
    ``workspaces`` would cascade-delete every API key. env.py runs with them off."""
    scripts = tmp_path / "migrations"
    shutil.copytree(migrate.script_location(), scripts,
                    ignore=shutil.ignore_patterns("__pycache__"))
    (scripts / "versions" / "0002_batch.py").write_text(BATCH_REVISION)
    engine = make_engine(f"sqlite:///{tmp_path}/batch.db")
    try:
        migrate.upgrade(engine)
        with engine.begin() as conn:
            conn.exec_driver_sql("INSERT INTO workspaces (id, name, created_at) "
                                 "VALUES ('w1', 'w', '2026-01-01')")
            conn.exec_driver_sql("INSERT INTO api_keys VALUES "
                                 "('k1', 'w1', 'abcdefabcdef', 'h', '2026-01-01', NULL)")
        for action, revision in ((command.upgrade, "0002"), (command.downgrade, "0001")):
            with engine.connect() as conn:
                config = migrate.alembic_config()
                config.set_main_option("script_location", str(scripts))
                config.attributes["connection"] = conn
                action(config, revision)
            with engine.connect() as conn:
                assert conn.exec_driver_sql("SELECT count(*) FROM api_keys").scalar() == 1
                assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    finally:
        engine.dispose()
