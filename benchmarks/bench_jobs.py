"""A job's wall time over HTTP on 1 and 2 Celery worker processes and on the embedded local
pool, beside the in-process local executor (`transient train`'s), and the Celery path's
overhead per unit.

    .venv/bin/python benchmarks/bench_jobs.py [--profile standard] [--runs 3]

Every service is a real process: `transient serve` on a scratch PostgreSQL database with
Redis at 127.0.0.1:6379 (database 13, flushed) and `transient worker --concurrency 1`
processes; the embedded pool is `transient serve` on SQLite with TRANSIENT_WORKERS=N. The
job's wall time is its ``timings.total_s`` (promotion to the stored result). Overhead per
unit = (wall × processes − Σ unit compute seconds) / units: the time a process is not
computing, per unit (claim, record, reduce, messages, waiting at stage barriers); the
in-process executor's own barrier wait is the floor it is compared with. Results: medians of
``--runs`` jobs per configuration, printed as Markdown rows for BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import redis
from _common import drop_database, machine, scratch_database

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.preparation import PreparedData
from core.recordings import load_folder
from core.search import JobSpec
from tests.api.helpers import TRANSIENT
from tests.workers.cluster import Cluster, zip_folder
from workers.local import LocalExecutor


def unit_seconds(c: Cluster, job_id: str) -> tuple[int, float]:
    if c.database_url is None:
        import sqlite3

        with sqlite3.connect(c.root / "data" / "transient.db") as conn:
            row = conn.execute("SELECT count(*), sum(seconds) FROM job_units WHERE job_id = ?",
                               (job_id,)).fetchone()
    else:
        row = c.sql("SELECT count(*), sum(seconds) FROM job_units WHERE job_id = %s", job_id)[0]
    return int(row[0]), float(row[1])


def run_jobs(c: Cluster, archive: Path, profile: str, runs: int) -> list[dict]:
    dataset = c.import_dataset(archive, "snap")
    out = []
    for _ in range(runs):
        job_id = c.submit(dataset, profile=profile)
        job = c.wait(job_id, timeout_s=3600)
        assert job["status"] == "succeeded", job
        units, compute = unit_seconds(c, job_id)
        out.append({"wall": c.result(job_id)["timings"]["total_s"], "units": units,
                    "compute": compute, "result": c.result(job_id)})
    return out


def summary(label: str, processes: int, jobs: list[dict], reference: float) -> str:
    wall = statistics.median(j["wall"] for j in jobs)
    units = jobs[0]["units"]
    overhead = statistics.median((j["wall"] * processes - j["compute"]) / j["units"] * 1000
                                 for j in jobs)
    return (f"| {label} | {processes} | {units} | {wall:.1f} | {overhead:.1f} | "
            f"{(wall - reference) / wall * 100:+.1f} % | {len(jobs)} |")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--profile", default="standard")
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="bench-jobs-"))
    folder = root / "snap"
    subprocess.run([TRANSIENT, "simulate", "--motion", "snap", "--out", str(folder)],
                   check=True, capture_output=True)
    archive = zip_folder(folder, root / "snap.zip")
    spec = JobSpec.create("snap", profile=args.profile)
    data = PreparedData.build(load_folder(folder), "snap", spec.settings, spec.seed)

    local: dict[int, float] = {}
    results = []
    for n in (1, 2):
        times = []
        for _ in range(args.runs):
            start = time.perf_counter()
            result, _, _ = LocalExecutor(n).run(spec, data)
            times.append(time.perf_counter() - start)
        local[n] = statistics.median(times)
        results.append(result)

    rows = [f"| in-process local executor (`transient train`) | {n} | – | {local[n]:.1f} | – "
            f"| reference | {args.runs} |" for n in (1, 2)]
    celery_wall = {}
    for n in (1, 2):
        database = scratch_database()
        client = redis.Redis(db=13)
        client.flushdb()
        c = Cluster(root / f"celery{n}", database, "redis://127.0.0.1:6379/13").serve()
        try:
            for _ in range(n):
                c.worker()
            jobs = run_jobs(c, archive, args.profile, args.runs)
        finally:
            c.close()
            drop_database(database)
        celery_wall[n] = statistics.median(j["wall"] for j in jobs)
        results += [j["result"] for j in jobs]
        rows.append(summary("Celery workers over HTTP (PostgreSQL, Redis)", n, jobs, local[n]))
    for n in (1, 2):
        c = Cluster(root / f"embedded{n}", None, None, TRANSIENT_WORKERS=str(n)).serve()
        try:
            jobs = run_jobs(c, archive, args.profile, args.runs)
        finally:
            c.close()
        results += [j["result"] for j in jobs]
        rows.append(summary("embedded local pool over HTTP (SQLite)", n, jobs, local[n]))

    same = {json.dumps({k: v for k, v in r.items() if k not in ("timings", "model")},
                       sort_keys=True)
            for r in results}
    assert len(same) == 1, "results differ between executors"
    print(f"machine: {machine()}\n")
    print(f"profile {args.profile}, simulate --motion snap (60 recordings); every executor "
          "gave the same result\n")
    print("| executor | processes | units | job wall (s) | overhead per unit (ms) "
          "| vs in-process | runs |")
    print("|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    print(f"\nCelery speedup, 2 vs 1 worker processes: {celery_wall[1] / celery_wall[2]:.2f}×")


if __name__ == "__main__":
    main()
