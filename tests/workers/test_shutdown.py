"""Graceful shutdown, with real processes: a SIGTERM'd worker or service finishes its
units or hands them back — none is left ``running`` under a dead process's token until
its lease expires — and exits in bounded time; the job then succeeds, with the same
result as ``transient train``, and no unit's delivery was counted by the shutdown.

Leases are 60 s here (the fault tests use 3 s): a unit abandoned by a shutdown would show
as ``running`` right after the exit, and a second delivery of it would show in
``deliveries``. The shared Redis at 127.0.0.1:6379 is used with a fresh database number,
as in ``test_distributed.py``.
"""

from __future__ import annotations

import os
import re
import signal
import sqlite3
import subprocess
import time

import pytest

from .cluster import Cluster, without_timings

#: how long a SIGTERM'd process may take to exit
EXIT_WITHIN_S = 60
LONG_LEASE = {"TRANSIENT_LEASE_S": "60"}


def terminate(process: subprocess.Popen, *, group: bool) -> float:
    """SIGTERM the process (or its whole session: the Celery main process and its pool
    children, or the service and its local pool, at once); seconds until it exited."""
    start = time.monotonic()
    if group:
        os.killpg(process.pid, signal.SIGTERM)
    else:
        os.kill(process.pid, signal.SIGTERM)
    try:
        process.wait(EXIT_WITHIN_S)
    except subprocess.TimeoutExpired:
        Cluster.kill(process)
        raise AssertionError(f"still running {EXIT_WITHIN_S} s after SIGTERM") from None
    return time.monotonic() - start


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def orphans(c: Cluster, job_id: str) -> list[tuple]:
    """Units ``running`` under a process that no longer exists."""
    rows = c.sql("SELECT stage, key, worker FROM job_units WHERE job_id = %s AND "
                 "status = 'running'", job_id)
    return [row for row in rows if not alive(int(row[2].rsplit(":", 1)[1]))]


def handed_back(log: str) -> int:
    return sum(1 for line in log.splitlines() if "handed back after" in line)


def test_sigterm_to_a_celery_worker_leaves_no_unit_running_and_the_job_succeeds(
        cluster, snap_zip, train_result):
    c = cluster(**LONG_LEASE)
    c.worker()  # the survivor
    warm = c.worker()
    job_id = c.submit(c.import_dataset(snap_zip, "snap"))
    c.wait(job_id, until=lambda job: job["units"]["done"] >= 60)
    # the main process only: Celery's warm shutdown lets its pool child finish the unit
    warm_s = terminate(warm, group=False)
    assert orphans(c, job_id) == [], c.log("worker2.log")[-3000:]

    grouped = c.worker()
    c.wait(job_id, until=lambda job: job["units"]["done"] >= 180
           or job["status"] != "running")
    # main process and pool child at once (systemd, kill -TERM -PGID): the child hands
    # its unit back before it exits
    group_s = terminate(grouped, group=True)
    assert orphans(c, job_id) == [], c.log("worker3.log")[-3000:]

    job = c.wait(job_id)
    assert job["status"] == "succeeded", job
    assert without_timings(c.result(job_id)) == without_timings(train_result)
    deliveries = c.sql("SELECT status, deliveries FROM job_units WHERE job_id = %s", job_id)
    assert {row for row in deliveries} == {("done", 1)}  # nothing ran twice, none refunded
    # the service's /metrics reads the broker's queue too, in the distributed mode
    metrics = c.client.get("/metrics").text
    assert re.search(r"^transient_broker_queue_messages \d", metrics, re.M), metrics
    assert "transient_jobs{status=\"succeeded\"} 1.0" in metrics
    back = handed_back(c.log("worker3.log"))
    print(f"celery SIGTERM: warm shutdown exited in {warm_s:.1f} s (rc {warm.returncode}); "
          f"group SIGTERM exited in {group_s:.1f} s (rc {grouped.returncode}), "
          f"{back} unit(s) handed back")
    assert warm_s < EXIT_WITHIN_S and group_s < EXIT_WITHIN_S


# -- the embedded local pool -------------------------------------------------------------
def units(c: Cluster, job_id: str) -> dict[tuple[str, str], tuple[str, int]]:
    with sqlite3.connect(c.root / "data" / "transient.db") as conn:
        rows = conn.execute("SELECT stage, key, status, deliveries FROM job_units "
                            "WHERE job_id = ?", (job_id,)).fetchall()
    return {(s, k): (status, deliveries) for s, k, status, deliveries in rows}


@pytest.mark.parametrize("group", [False, True], ids=["service", "service-and-pool"])
def test_sigterm_to_the_embedded_service_mid_job_resumes_with_no_delivery_counted(
        tmp_path, snap_zip, train_result, group):
    c = Cluster(tmp_path, None, None, TRANSIENT_WORKERS="2", **LONG_LEASE).serve()
    try:
        job_id = c.submit(c.import_dataset(snap_zip, "snap"))
        c.wait(job_id, until=lambda job: job["units"]["done"] >= 120)
        seconds = terminate(c.processes[0], group=group)
        log = c.log("serve.log")
        assert c.processes[0].returncode == 0, log[-3000:]
        assert "stopped the supervisor and the local pool" in log
        before = units(c, job_id)
        assert not [k for k, (status, _) in before.items() if status == "running"], log[-3000:]
        done = {k: v for k, v in before.items() if v[0] == "done"}
        assert len(done) >= 120
        c.client.close()
        c.serve()
        job = c.wait(job_id)
        assert job["status"] == "succeeded", job
        assert without_timings(c.result(job_id)) == without_timings(train_result)
        after = units(c, job_id)
        assert all(after[k] == v for k, v in done.items())  # nothing done ran again
        assert set(after.values()) == {("done", 1)}  # the shutdown counted no delivery
        print(f"embedded SIGTERM ({'group' if group else 'service'}): exited in "
              f"{seconds:.1f} s with {len(done)} of {len(after)} units done, "
              f"{handed_back(log)} unit(s) handed back")
        assert seconds < EXIT_WITHIN_S
    finally:
        c.close()
