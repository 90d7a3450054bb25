"""Settings, engines and models on real SQLite and PostgreSQL databases."""

from __future__ import annotations

import sqlite3
import threading
import time
import uuid
from datetime import UTC, datetime, timedelta, timezone
from pathlib import Path

import pytest
from sqlalchemy import delete, func, select, text
from sqlalchemy.exc import IntegrityError, StatementError

from api.db import (
    ApiKey,
    Dataset,
    Recording,
    Workspace,
    make_engine,
    make_sessionmaker,
    read_only,
    transaction,
)
from api.db.session import READ_ONLY
from api.settings import GiB, MiB, ServiceSettings, SettingsError, load_settings

# -- settings ------------------------------------------------------------------------------


def test_settings_defaults_derive_everything_from_the_data_dir(clean_env, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    s = ServiceSettings()
    assert s.data_dir == Path("transient-data")
    assert s.data_path == tmp_path.resolve() / "transient-data"
    assert s.effective_database_url == f"sqlite:///{tmp_path.resolve()}/transient-data/transient.db"
    assert s.effective_artifacts_dir == tmp_path.resolve() / "transient-data" / "artifacts"
    assert s.is_sqlite and s.is_embedded and s.broker_url is None
    assert (s.max_upload_bytes, s.max_multipart_parts, s.max_field_bytes) == (GiB, 16, MiB)
    assert (s.zip_max_members, s.zip_max_ratio, s.zip_max_bytes) == (10_000, 200, 4 * GiB)
    assert s.max_running_jobs == 2


def test_settings_come_from_transient_variables(clean_env, tmp_path, monkeypatch):
    monkeypatch.setenv("TRANSIENT_DATA_DIR", str(tmp_path / "d"))
    monkeypatch.setenv("TRANSIENT_ARTIFACTS_DIR", str(tmp_path / "shared"))
    monkeypatch.setenv("TRANSIENT_BROKER_URL", "redis://127.0.0.1:6379/0")
    monkeypatch.setenv("TRANSIENT_MAX_RUNNING_JOBS", "5")
    monkeypatch.setenv("transient_zip_max_ratio", "50.5")
    s = ServiceSettings()
    assert s.effective_database_url == f"sqlite:///{tmp_path}/d/transient.db"
    assert s.effective_artifacts_dir == tmp_path / "shared"
    assert not s.is_embedded and s.max_running_jobs == 5 and s.zip_max_ratio == 50.5
    # a command-line option wins over the environment; None means "not given"
    assert load_settings(data_dir=tmp_path / "cli").sqlite_path == tmp_path / "cli/transient.db"
    assert load_settings(data_dir=None).data_path == tmp_path / "d"


@pytest.mark.parametrize(("given", "effective"), [
    ("postgresql://u:p%40ss@db:5432/transient", "postgresql+psycopg://u:p%40ss@db:5432/transient"),
    ("postgres://u@db/transient", "postgresql+psycopg://u@db/transient"),
    ("postgresql+psycopg://u@db/transient", "postgresql+psycopg://u@db/transient"),
    ("sqlite:////srv/t.db", "sqlite:////srv/t.db"),
])
def test_database_urls_are_normalised_to_psycopg3(clean_env, monkeypatch, given, effective):
    monkeypatch.setenv("TRANSIENT_DATABASE_URL", given)
    s = ServiceSettings()
    assert s.effective_database_url == effective
    assert s.is_sqlite == effective.startswith("sqlite")


def test_a_blank_database_url_means_the_embedded_default(clean_env, monkeypatch, tmp_path):
    monkeypatch.setenv("TRANSIENT_DATABASE_URL", "  ")
    monkeypatch.setenv("TRANSIENT_DATA_DIR", str(tmp_path))
    assert ServiceSettings().effective_database_url == f"sqlite:///{tmp_path}/transient.db"


@pytest.mark.parametrize(("name", "value", "says"), [
    ("TRANSIENT_DATABASE_URL", "mysql://u@h/db", "unsupported database 'mysql'"),
    ("TRANSIENT_DATABASE_URL", "not a url", "is not a database URL"),
    ("TRANSIENT_MAX_UPLOAD_BYTES", "0", "greater than 0"),
    ("TRANSIENT_MAX_UPLOAD_BYTES", "lots", "valid integer"),
    ("TRANSIENT_ZIP_MAX_RATIO", "0.5", "greater than or equal to 1"),
    ("TRANSIENT_MAX_RUNNING_JOBS", "-1", "greater than 0"),
    ("TRANSIENT_DATA_DIR", "", "must name a directory"),
])
def test_invalid_settings_name_the_variable(clean_env, monkeypatch, name, value, says):
    monkeypatch.setenv(name, value)
    with pytest.raises(SettingsError) as caught:
        load_settings()
    assert name in str(caught.value) and says in str(caught.value)


def test_a_data_dir_that_is_a_file_is_refused(clean_env, tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(SettingsError, match="exists and is not a directory"):
        load_settings(data_dir=tmp_path / "f")


def test_ensure_dirs_creates_data_and_artifacts(clean_env, tmp_path):
    s = load_settings(data_dir=tmp_path / "a" / "b")
    s.ensure_dirs()
    assert s.data_path.is_dir() and s.effective_artifacts_dir.is_dir()


# -- SQLite engine: pragmas, BEGIN IMMEDIATE, concurrent writers ---------------------------


@pytest.fixture
def sqlite_url(tmp_path) -> str:
    return f"sqlite:///{tmp_path}/sub/dir/t.db"  # the folder is created by make_engine


def test_sqlite_pragmas_hold_on_every_pooled_connection(sqlite_url):
    engine = make_engine(sqlite_url)
    try:
        # two distinct DBAPI connections at once; deferred BEGINs, or b would wait for a
        with engine.connect() as a, engine.connect() as b:
            a, b = (c.execution_options(**{READ_ONLY: True}) for c in (a, b))
            for conn in (a, b):
                assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
                assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
                assert conn.exec_driver_sql("PRAGMA busy_timeout").scalar() == 30_000
            assert a.connection.dbapi_connection is not b.connection.dbapi_connection
    finally:
        engine.dispose()


def _other_writer_is_locked_out(path: str) -> bool:
    """Whether a plain sqlite3 connection that does not wait can take the write lock."""
    other = sqlite3.connect(path, timeout=0, isolation_level=None)
    try:
        other.execute("BEGIN IMMEDIATE")
    except sqlite3.OperationalError as exc:
        assert "locked" in str(exc)
        return True
    else:
        other.execute("ROLLBACK")
        return False
    finally:
        other.close()


def test_every_transaction_takes_the_write_lock_at_begin(sqlite_url):
    engine = make_engine(sqlite_url)
    path = engine.url.database
    sessions = make_sessionmaker(engine)
    try:
        with engine.begin() as conn:
            conn.exec_driver_sql("CREATE TABLE t (n INTEGER)")
        with transaction(sessions) as session:
            session.execute(text("SELECT count(*) FROM t")).scalar()  # a read only
            assert _other_writer_is_locked_out(path)  # yet the lock is held: IMMEDIATE
        assert not _other_writer_is_locked_out(path)  # released at commit
        with read_only(sessions) as session:  # a deferred BEGIN: no lock for reads
            assert session.execute(text("SELECT count(*) FROM t")).scalar() == 0
            assert not _other_writer_is_locked_out(path)
    finally:
        engine.dispose()


def test_two_concurrent_writers_never_see_database_is_locked(sqlite_url):
    """Read-modify-write from two threads with their own engines (so their own SQLite
    connections, as two processes would have). With deferred BEGINs the second writer's
    lock upgrade fails at once with "database is locked"; with BEGIN IMMEDIATE it waits
    on the busy timeout, and no increment is lost."""
    setup = make_engine(sqlite_url)
    with setup.begin() as conn:
        conn.exec_driver_sql("CREATE TABLE counter (n INTEGER NOT NULL)")
        conn.exec_driver_sql("INSERT INTO counter VALUES (0)")
    setup.dispose()
    rounds, errors = 40, []
    start = threading.Barrier(2)

    def writer() -> None:
        engine = make_engine(sqlite_url)
        sessions = make_sessionmaker(engine)
        try:
            start.wait()
            for _ in range(rounds):
                with transaction(sessions) as session:
                    n = session.execute(text("SELECT n FROM counter")).scalar_one()
                    time.sleep(0.002)  # widen the window between the read and the write
                    session.execute(text("UPDATE counter SET n = :n"), {"n": n + 1})
        except Exception as exc:  # reported below
            errors.append(exc)
        finally:
            engine.dispose()

    threads = [threading.Thread(target=writer) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not errors, errors
    check = make_engine(sqlite_url)
    with check.connect() as conn:
        assert conn.exec_driver_sql("SELECT n FROM counter").scalar() == 2 * rounds
    check.dispose()


def test_transaction_commits_or_rolls_back(sessions):
    name = f"tx-{uuid.uuid4().hex[:8]}"
    with pytest.raises(RuntimeError), transaction(sessions) as session:
        session.add(Workspace(name=name))
        session.flush()
        raise RuntimeError("boom")
    with transaction(sessions) as session:
        assert session.scalars(select(Workspace).where(Workspace.name == name)).first() is None
        session.add(Workspace(name=name))
    with read_only(sessions) as session:
        assert session.scalars(select(Workspace).where(Workspace.name == name)).one()


# -- models on both backends -------------------------------------------------------------


def _workspace_with_data(sessions, tag: str) -> tuple[str, str, str]:
    with transaction(sessions) as s:
        ws = Workspace(name=f"ws-{tag}")
        ds = Dataset(workspace=ws, name="snaps", channels=["Fz", "Tx"], sample_rate_hz=250.0)
        rec = Recording(
            workspace=ws, dataset=ds, sha256="a" * 64, format="csv", array_sha256="b" * 64,
            group="part01", events=[{"label": "snap", "index": 612}], n_samples=1000,
            channels=["Fz", "Tx"], sample_rate_hz=250.0, original_name="../../etc/passwd",
        )
        s.add_all([ws, rec, ApiKey(workspace=ws, prefix=tag[:12], secret_hash="c" * 64)])
    return ws.id, ds.id, rec.id


def test_rows_round_trip_with_json_and_aware_utc_times(sessions):
    before = datetime.now(UTC)
    _, dataset_id, recording_id = _workspace_with_data(sessions, uuid.uuid4().hex[:12])
    with read_only(sessions) as s:
        rec = s.get(Recording, recording_id)
        assert rec.events == [{"label": "snap", "index": 612}]
        assert rec.channels == ["Fz", "Tx"] and rec.dataset.channels == ["Fz", "Tx"]
        assert rec.original_name == "../../etc/passwd"  # metadata only, stored verbatim
        assert rec.created_at.tzinfo is not None and rec.created_at.utcoffset() == timedelta(0)
        assert before - timedelta(seconds=5) <= rec.created_at <= datetime.now(UTC)
        assert uuid.UUID(rec.id) and uuid.UUID(dataset_id)
    # a non-UTC aware time is stored as the same instant; a naive one is refused
    cet = datetime(2026, 1, 1, 12, 0, tzinfo=timezone(timedelta(hours=1)))
    with transaction(sessions) as s:
        s.get(Recording, recording_id).created_at = cet
    with read_only(sessions) as s:
        assert s.get(Recording, recording_id).created_at == cet
        assert s.get(Recording, recording_id).created_at.tzinfo == UTC
    with pytest.raises(StatementError, match="naive datetime"), transaction(sessions) as s:
        s.get(Recording, recording_id).created_at = datetime(2026, 1, 1)


def test_unique_constraints(sessions):
    tag = uuid.uuid4().hex[:12]
    ws_id, ds_id, _ = _workspace_with_data(sessions, tag)
    with pytest.raises(IntegrityError), transaction(sessions) as s:  # same upload twice
        s.add(Recording(workspace_id=ws_id, dataset_id=ds_id, sha256="a" * 64, format="csv",
                        array_sha256="b" * 64, group="g", n_samples=1, channels=["Fz"],
                        sample_rate_hz=1.0))
    with pytest.raises(IntegrityError), transaction(sessions) as s:  # same dataset name
        s.add(Dataset(workspace_id=ws_id, name="snaps"))
    with pytest.raises(IntegrityError), transaction(sessions) as s:  # same workspace name
        s.add(Workspace(name=f"ws-{tag}"))
    with pytest.raises(IntegrityError), transaction(sessions) as s:  # same key prefix
        s.add(ApiKey(workspace_id=ws_id, prefix=tag, secret_hash="d" * 64))
    with transaction(sessions) as s:  # the same name in another workspace is fine
        other = Workspace(name=f"other-{tag}")
        s.add_all([other, Dataset(workspace=other, name="snaps")])


def test_foreign_keys_are_enforced(sessions):
    with pytest.raises(IntegrityError), transaction(sessions) as s:
        s.add(Dataset(workspace_id=str(uuid.uuid4()), name="orphan"))


def test_deleting_in_the_database_cascades(sessions):
    """ON DELETE CASCADE in the schema itself (Core deletes, no ORM cascade involved)."""
    ws_id, ds_id, rec_id = _workspace_with_data(sessions, uuid.uuid4().hex[:12])
    with transaction(sessions) as s:
        s.execute(delete(Dataset).where(Dataset.id == ds_id))
    with read_only(sessions) as s:
        assert s.get(Recording, rec_id) is None and s.get(Workspace, ws_id) is not None
    ws_id, _, rec_id = _workspace_with_data(sessions, uuid.uuid4().hex[:12])
    with transaction(sessions) as s:
        s.execute(delete(Workspace).where(Workspace.id == ws_id))
    with read_only(sessions) as s:
        for model in (ApiKey, Dataset, Recording):
            count = s.scalar(select(func.count()).select_from(model)
                             .where(model.workspace_id == ws_id))
            assert count == 0, model
