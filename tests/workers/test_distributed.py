"""Jobs over HTTP on real `transient worker` processes (Celery on Redis, PostgreSQL), and
on the embedded local pool: the same result as `transient train`, through worker deaths,
broker restarts, terminated database connections, cancellation and crash loops.

No eager mode, no mocks: every service is a real process. The shared Redis at
127.0.0.1:6379 carries the plain runs (one database number per test, flushed first); the
tests that stop and restart the broker get a redis-server of their own on a free port.
"""

from __future__ import annotations

import os
import signal
import time

from .cluster import Cluster, RedisServer, without_timings


def unit_rows(c: Cluster, job_id: str) -> list[tuple]:
    return c.sql("SELECT stage, key, status, deliveries, started_at, record IS NOT NULL "
                 "FROM job_units WHERE job_id = %s", job_id)


def assert_one_record_per_unit(c: Cluster, job_id: str) -> int:
    """Every unit done, with one record, one row per (stage, key); returns how many units
    ran more than once."""
    rows = unit_rows(c, job_id)
    assert len({(stage, key) for stage, key, *_ in rows}) == len(rows)
    assert all(status == "done" and has_record for _, _, status, _, _, has_record in rows)
    return sum(1 for row in rows if row[3] > 1)


def test_a_job_on_two_celery_workers_equals_train_and_the_local_pool(
        cluster, tmp_path, snap_zip, train_result):
    c = cluster()
    c.worker()
    c.worker()
    dataset = c.import_dataset(snap_zip, "snap")
    job_id = c.submit(dataset)
    job = c.wait(job_id)
    assert job["status"] == "succeeded", job
    assert job["units"]["failed"] == 0 and job["progress"]["done"] == job["progress"]["total"]
    celery = c.result(job_id)
    assert without_timings(celery) == without_timings(train_result)
    assert set(celery["timings"]["stages_s"]) == set(train_result["timings"]["stages_s"])
    assert assert_one_record_per_unit(c, job_id) == 0
    # both workers took part
    workers = {w for (w,) in c.sql("SELECT DISTINCT worker FROM job_units WHERE job_id = %s",
                                   job_id)}
    assert len(workers) == 2

    embedded = Cluster(tmp_path / "embedded", None, None, TRANSIENT_WORKERS="2").serve()
    try:
        local_job = embedded.submit(embedded.import_dataset(snap_zip, "snap"))
        assert embedded.wait(local_job)["status"] == "succeeded"
        assert without_timings(embedded.result(local_job)) == without_timings(train_result)
    finally:
        embedded.close()


def test_sigkill_of_one_of_two_workers_half_way_loses_nothing(cluster, snap_zip, train_result):
    c = cluster()
    doomed = c.worker()
    c.worker()
    job_id = c.submit(c.import_dataset(snap_zip, "snap"))
    c.wait(job_id, until=lambda job: job["units"]["done"] >= 150)
    c.kill(doomed)
    job = c.wait(job_id)
    assert job["status"] == "succeeded", job
    assert without_timings(c.result(job_id)) == without_timings(train_result)
    twice = assert_one_record_per_unit(c, job_id)
    assert twice <= 2  # the unit it was running, if the kill caught one mid-run
    print(f"SIGKILL: {twice} unit(s) ran twice of {job['units']['total']}")


def test_a_broker_restart_mid_job_loses_nothing(cluster, tmp_path, snap_zip, train_result):
    broker = RedisServer(tmp_path).start()
    try:
        c = cluster(broker.url)
        c.worker()
        c.worker()
        job_id = c.submit(c.import_dataset(snap_zip, "snap"))
        c.wait(job_id, until=lambda job: job["units"]["done"] >= 60)
        broker.stop()  # Redis keeps nothing on disk: every queued message is gone
        c.wait(job_id, until=lambda job: True)
        broker.start()
        job = c.wait(job_id)
        assert job["status"] == "succeeded", job
        assert without_timings(c.result(job_id)) == without_timings(train_result)
        twice = assert_one_record_per_unit(c, job_id)
        lost = [line for line in c.log("serve.log").splitlines() if "lost by the broker" in line]
        assert lost
        print(f"broker restart: {lost[0].strip()}; {twice} unit(s) ran twice")
    finally:
        broker.stop()


def test_a_job_submitted_while_the_broker_is_down_runs_once_it_is_back(
        cluster, tmp_path, snap_zip, train_result):
    broker = RedisServer(tmp_path).start()
    try:
        c = cluster(broker.url)
        c.worker()
        dataset = c.import_dataset(snap_zip, "snap")
        broker.stop()
        job_id = c.submit(dataset)  # 202: the job and its units are in the outbox
        assert c.wait(job_id, until=lambda job: True)["units"]["done"] == 0
        assert c.sql("SELECT count(*) FROM job_units WHERE job_id = %s AND "
                     "dispatched_at IS NOT NULL", job_id) == [(0,)]
        broker.start()
        job = c.wait(job_id)
        assert job["status"] == "succeeded", job
        assert without_timings(c.result(job_id)) == without_timings(train_result)
    finally:
        broker.stop()


def test_terminated_database_connections_mid_job_lose_nothing(cluster, snap_zip, train_result):
    c = cluster()
    c.worker()
    c.worker()
    job_id = c.submit(c.import_dataset(snap_zip, "snap"))
    database = c.sql("SELECT current_database()")[0][0]
    terminated = 0
    for threshold in (40, 120, 220):
        c.wait(job_id, until=lambda job, t=threshold: job["units"]["done"] >= t
               or job["status"] != "running")
        terminated += len(c.sql(
            "SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
            "WHERE datname = %s AND pid <> pg_backend_pid()", database))
    assert terminated >= 3
    job = c.wait(job_id)
    assert job["status"] == "succeeded", job
    assert without_timings(c.result(job_id)) == without_timings(train_result)
    twice = assert_one_record_per_unit(c, job_id)
    print(f"pg_terminate_backend: {terminated} connections terminated in 3 rounds; "
          f"{twice} unit(s) ran twice")


def test_cancel_mid_job_starts_no_unit_after_it(cluster, snap_zip):
    c = cluster()
    c.worker()
    c.worker()
    job_id = c.submit(c.import_dataset(snap_zip, "snap"))
    c.wait(job_id, until=lambda job: job["units"]["done"] >= 50)
    answer = c.client.post(f"/v1/jobs/{job_id}/cancel")
    assert answer.status_code == 200 and answer.json()["status"] == "cancelled"
    done_at_cancel = answer.json()["units"]["done"]
    time.sleep(3)  # workers keep receiving this job's messages; none may start a unit
    (cancelled_at,) = c.sql("SELECT cancelled_at FROM jobs WHERE id = %s", job_id)[0]
    rows = unit_rows(c, job_id)
    assert all(started is None or started <= cancelled_at for *_, started, _ in rows)
    done_after = sum(1 for row in rows if row[2] == "done")
    assert done_after <= done_at_cancel + 2  # the ≤ 1 unit per worker already running
    print(f"cancel: {done_at_cancel} units done when it answered, {done_after} after 3 s; "
          f"no unit started after {cancelled_at}")
    job = c.job(job_id)
    assert job["status"] == "cancelled"
    assert c.client.get(f"/v1/jobs/{job_id}/results").status_code == 409
    assert c.client.post(f"/v1/jobs/{job_id}/cancel").status_code == 409


def test_a_unit_that_always_kills_its_process_fails_the_job_at_the_delivery_cap(
        cluster, snap_zip):
    c = cluster(TRANSIENT_MAX_DELIVERIES="2")
    c.worker()
    job_id = c.submit(c.import_dataset(snap_zip, "snap"))
    (unit_id,) = c.sql("SELECT id FROM job_units WHERE job_id = %s AND seq = 5", job_id)[0]
    killed: set[str] = set()
    start = time.monotonic()
    deadline = start + 120
    while c.job(job_id)["status"] == "running":
        # the unit's process dies whenever it runs that unit (like a segfault in it)
        for status, worker in c.sql("SELECT status, worker FROM job_units WHERE id = %s",
                                    unit_id):
            if status == "running" and worker not in killed:
                os.kill(int(worker.rsplit(":", 1)[1]), signal.SIGKILL)
                killed.add(worker)
        assert time.monotonic() < deadline, c.log("serve.log")[-2000:]
        time.sleep(0.05)
    job = c.job(job_id)
    assert job["status"] == "failed", job
    assert "delivery cap is 2" in job["error"] and "channels:" in job["error"]
    assert len(killed) == 2  # two deliveries, each in a fresh pool process
    (deliveries, status), = c.sql("SELECT deliveries, status FROM job_units WHERE id = %s",
                                  unit_id)
    assert (deliveries, status) == (2, "failed")
    # the worker itself survived its children and takes new work
    assert c.workers[0].poll() is None
    print(f"crash loop: failed after {time.monotonic() - start:.1f} s: {job['error']}")


def test_both_workers_killed_and_restarted_later_resume_the_job(cluster, snap_zip,
                                                                 train_result):
    c = cluster()
    first = [c.worker(), c.worker()]
    job_id = c.submit(c.import_dataset(snap_zip, "snap"))
    c.wait(job_id, until=lambda job: job["units"]["done"] >= 120)
    for worker in first:
        c.kill(worker)
    stalled = c.job(job_id)["units"]["done"]
    time.sleep(5)  # nobody works: the job waits, its units' leases expire
    assert c.job(job_id)["units"]["done"] == stalled
    c.worker()
    c.worker()
    job = c.wait(job_id)
    assert job["status"] == "succeeded", job
    assert without_timings(c.result(job_id)) == without_timings(train_result)
    twice = assert_one_record_per_unit(c, job_id)
    assert twice <= 2  # at most the unit each killed worker was running
    print(f"both workers killed at {stalled} units done, restarted 5 s later: "
          f"{twice} unit(s) ran twice")


def _postgres(action: str) -> None:
    import subprocess
    from pathlib import Path

    (version,) = [p.name for p in Path("/etc/postgresql").iterdir()]
    subprocess.run(["pg_ctlcluster", "--skip-systemctl-redirect", version, "main", action],
                   check=True, capture_output=True, timeout=120)


def test_a_database_restart_mid_job_loses_nothing(cluster, snap_zip, train_result):
    c = cluster()
    c.worker()
    c.worker()
    job_id = c.submit(c.import_dataset(snap_zip, "snap"))
    c.wait(job_id, until=lambda job: job["units"]["done"] >= 80)
    try:
        _postgres("stop")
        time.sleep(3)  # workers and the supervisor retry with backoff meanwhile
    finally:
        _postgres("start")
    job = c.wait(job_id)
    assert job["status"] == "succeeded", job
    assert without_timings(c.result(job_id)) == without_timings(train_result)
    twice = assert_one_record_per_unit(c, job_id)
    print(f"PostgreSQL stopped 3 s mid-job and started again: {twice} unit(s) ran twice")
