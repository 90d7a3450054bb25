"""The embedded mode's local pool (SQLite, no broker) and `transient worker`'s start-up
checks: a service killed mid-job resumes where it was once it is started again."""

from __future__ import annotations

import sqlite3
import subprocess

from tests.api.helpers import TRANSIENT

from .cluster import Cluster, clean_environment, without_timings


def units(c: Cluster, job_id: str) -> dict[tuple[str, str], tuple[str, int]]:
    with sqlite3.connect(c.root / "data" / "transient.db") as conn:
        rows = conn.execute("SELECT stage, key, status, deliveries FROM job_units "
                            "WHERE job_id = ?", (job_id,)).fetchall()
    assert len({(s, k) for s, k, *_ in rows}) == len(rows)
    return {(s, k): (status, deliveries) for s, k, status, deliveries in rows}


def test_a_service_killed_mid_job_resumes_where_it_was(tmp_path, snap_zip, train_result):
    c = Cluster(tmp_path, None, None, TRANSIENT_WORKERS="2").serve()
    try:
        job_id = c.submit(c.import_dataset(snap_zip, "snap"))
        c.wait(job_id, until=lambda job: job["units"]["done"] >= 120)
        c.kill(c.processes[0])  # the API, its supervisor and its pool, all at once
        before = {k: v for k, v in units(c, job_id).items() if v[0] == "done"}
        assert len(before) >= 120
        c.client.close()
        c.serve()
        job = c.wait(job_id)
        assert job["status"] == "succeeded", job
        assert without_timings(c.result(job_id)) == without_timings(train_result)
        after = units(c, job_id)
        assert all(after[k] == v for k, v in before.items())  # nothing done ran again
        assert all(status == "done" for status, _ in after.values())
        assert sum(1 for _, d in after.values() if d > 1) <= 2  # the two in flight at most
    finally:
        c.close()


def worker(tmp_path, **env: str) -> subprocess.CompletedProcess:
    environment = clean_environment() | {"TRANSIENT_DATA_DIR": str(tmp_path)} | env
    return subprocess.run([TRANSIENT, "worker"], env=environment, capture_output=True,
                          text=True, timeout=60)


def test_a_worker_without_a_broker_refuses_to_start(tmp_path):
    done = worker(tmp_path)
    assert done.returncode == 2 and "TRANSIENT_BROKER_URL is not set" in done.stderr


def test_a_worker_refuses_a_visibility_timeout_shorter_than_the_time_limit(tmp_path):
    done = worker(tmp_path, TRANSIENT_BROKER_URL="redis://127.0.0.1:6379/12",
                  TRANSIENT_UNIT_TIME_LIMIT_S="600", TRANSIENT_VISIBILITY_TIMEOUT_S="300")
    assert done.returncode == 2
    assert "TRANSIENT_VISIBILITY_TIMEOUT_S=300 must exceed" in done.stderr


def test_a_worker_refuses_a_database_that_is_not_migrated(tmp_path):
    done = worker(tmp_path, TRANSIENT_BROKER_URL="redis://127.0.0.1:6379/12")
    assert done.returncode == 2 and "transient db upgrade" in done.stderr
