"""A bounded load test of the HTTP API on loopback: concurrent uploads, polling and job
submissions against the embedded default and against PostgreSQL + Redis + one worker.

    .venv/bin/python benchmarks/load.py [--duration 120] [--mode embedded|distributed|both]
                                        [--uploaders 4] [--pollers 4] [--submit-every 20]

Every service is a real process (``tests/workers/cluster.py``): ``transient serve`` on
SQLite with its local pool of 2 (embedded), or on a scratch PostgreSQL database with Redis
at 127.0.0.1:6379 database 11 (flushed) and one ``transient worker --concurrency 1``
(distributed). For ``--duration`` seconds, K uploaders each POST distinct ~2,000-row
6-channel CSVs (with group and events fields) to one dataset, P pollers GET
``/v1/jobs/{id}``, ``/v1/jobs`` and ``/v1/datasets/{id}/recordings`` in a loop, and one
submitter submits a ``quick`` job on a pre-imported simulated snap dataset every
``--submit-every`` seconds. Every request's route, status and latency are recorded; the
table gives per mode and route the requests, errors (status >= 500 or a transport
error), unexpected 4xx, p50/p95/p99 latency and how many bodies said "database is
locked" (must be 0), as Markdown rows.
"""

from __future__ import annotations

import argparse
import io
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
import redis
from _common import drop_database, scratch_database

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.api.helpers import TRANSIENT
from tests.workers.cluster import FINAL, Cluster, zip_folder

REDIS_DB = 11
HEADER = "t,Fx,Fy,Fz,Tx,Ty,Tz\n"
#: the statuses each route is expected to answer; anything else < 500 is an unexpected 4xx
EXPECTED = {"POST /v1/datasets/{id}/recordings": (200, 201), "POST /v1/jobs": (202,)}


def csv_body(seed: int, rows: int = 2000) -> bytes:
    """A distinct 6-channel CSV of ``rows`` rows at 250 Hz."""
    rng = np.random.default_rng(seed)
    data = np.column_stack([np.arange(rows) / 250.0, rng.normal(size=(rows, 6))])
    out = io.StringIO()
    out.write(HEADER)
    np.savetxt(out, data, fmt="%.6f", delimiter=",")
    return out.getvalue().encode()


@dataclass
class Sample:
    route: str
    status: int  # 0: transport error
    ms: float
    locked: bool


class Load:
    """The shared state of one run: the samples, the latest job, the stop flag."""

    def __init__(self, cluster: Cluster, dataset: str, snap: str) -> None:
        self.base = str(cluster.client.base_url)
        self.headers = dict(cluster.client.headers)
        self.dataset, self.snap = dataset, snap
        self.samples: list[Sample] = []
        self.jobs: list[str] = []
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.seed = 0

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.base, headers=self.headers, timeout=60)

    def call(self, client: httpx.Client, route: str, method: str, url: str, **kw):
        began = time.perf_counter()
        try:
            answer = client.request(method, url, **kw)
        except httpx.TransportError:
            answer = None
        ms = (time.perf_counter() - began) * 1000
        status = answer.status_code if answer is not None else 0
        locked = answer is not None and "database is locked" in answer.text
        with self.lock:
            self.samples.append(Sample(route, status, ms, locked))
        return answer

    def next_seed(self) -> int:
        with self.lock:
            self.seed += 1
            return self.seed

    def uploader(self) -> None:
        with self.client() as client:
            while not self.stop.is_set():
                seed = self.next_seed()
                body = csv_body(seed)
                self.call(client, "POST /v1/datasets/{id}/recordings", "POST",
                          f"/v1/datasets/{self.dataset}/recordings",
                          data={"group": f"part{seed % 10:02d}",
                                "events": '[{"label": "snap", "index": 120}]'},
                          files={"file": (f"rec{seed}.csv", io.BytesIO(body), "text/csv")})

    def poller(self) -> None:
        with self.client() as client:
            while not self.stop.is_set():
                with self.lock:
                    job = self.jobs[-1] if self.jobs else None
                if job is not None:
                    self.call(client, "GET /v1/jobs/{id}", "GET", f"/v1/jobs/{job}")
                self.call(client, "GET /v1/jobs", "GET", "/v1/jobs")
                self.call(client, "GET /v1/datasets/{id}/recordings", "GET",
                          f"/v1/datasets/{self.dataset}/recordings")

    def submitter(self, every_s: float) -> None:
        with self.client() as client:
            while not self.stop.is_set():
                answer = self.call(client, "POST /v1/jobs", "POST", "/v1/jobs",
                                   json={"dataset_id": self.snap, "event": "snap",
                                         "profile": "quick"})
                if answer is not None and answer.status_code == 202:
                    with self.lock:
                        self.jobs.append(answer.json()["id"])
                self.stop.wait(every_s)


def run(cluster: Cluster, archive: Path, args) -> tuple[list[Sample], dict]:
    snap = cluster.import_dataset(archive, "snap")
    created = cluster.client.post("/v1/datasets", json={"name": "load"})
    assert created.status_code == 201, created.text
    load = Load(cluster, created.json()["id"], snap)
    threads = [threading.Thread(target=load.uploader) for _ in range(args.uploaders)]
    threads += [threading.Thread(target=load.poller) for _ in range(args.pollers)]
    threads.append(threading.Thread(target=load.submitter, args=(args.submit_every,)))
    for thread in threads:
        thread.start()
    time.sleep(args.duration)
    load.stop.set()
    for thread in threads:
        thread.join(120)
    # the jobs submitted under load, given a bounded time to finish
    deadline = time.monotonic() + 120
    statuses: dict[str, str] = {}
    while True:
        statuses = {j: cluster.job(j)["status"] for j in load.jobs}
        if all(s in FINAL for s in statuses.values()) or time.monotonic() > deadline:
            break
        time.sleep(1)
    jobs: dict[str, int] = {}
    for status in statuses.values():
        jobs[status] = jobs.get(status, 0) + 1
    return load.samples, jobs


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def rows(mode: str, samples: list[Sample]) -> list[str]:
    out = []
    routes = sorted({s.route for s in samples})
    for route in [*routes, "all"]:
        picked = [s for s in samples if route in ("all", s.route)]
        ms = [s.ms for s in picked]
        errors = sum(1 for s in picked if s.status == 0 or s.status >= 500)
        unexpected = sum(1 for s in picked if 400 <= s.status < 500
                         and s.status not in EXPECTED.get(s.route, (200,)))
        locked = sum(1 for s in picked if s.locked)
        out.append(f"| {mode} | {route} | {len(picked)} | {errors} | {unexpected} | "
                   f"{percentile(ms, 50):.1f} | {percentile(ms, 95):.1f} | "
                   f"{percentile(ms, 99):.1f} | {locked} |")
    return out


def status_counts(samples: list[Sample]) -> str:
    counts: dict[tuple[str, int], int] = {}
    for s in samples:
        counts[(s.route, s.status)] = counts.get((s.route, s.status), 0) + 1
    return ", ".join(f"{route} {status}: {n}" for (route, status), n in sorted(counts.items()))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=120)
    parser.add_argument("--mode", choices=("embedded", "distributed", "both"), default="both")
    parser.add_argument("--uploaders", type=int, default=4)
    parser.add_argument("--pollers", type=int, default=4)
    parser.add_argument("--submit-every", type=float, default=20)
    args = parser.parse_args()
    modes = ["embedded", "distributed"] if args.mode == "both" else [args.mode]
    table = ["| mode | route | requests | errors (5xx/transport) | unexpected 4xx | "
             "p50 ms | p95 ms | p99 ms | \"database is locked\" |",
             "|---|---|---|---|---|---|---|---|---|"]
    notes = []
    with tempfile.TemporaryDirectory(prefix="transient-load-") as tmp:
        root = Path(tmp)
        folder = root / "snap"
        subprocess.run([TRANSIENT, "simulate", "--motion", "snap", "--out", str(folder)],
                       check=True, capture_output=True)
        archive = zip_folder(folder, root / "snap.zip")
        for mode in modes:
            database = None
            if mode == "embedded":
                cluster = Cluster(root / mode, None, None)
            else:
                redis.Redis(db=REDIS_DB).flushdb()
                database = scratch_database("transient_load")
                cluster = Cluster(root / mode, database,
                                  f"redis://127.0.0.1:6379/{REDIS_DB}")
            try:
                cluster.serve()
                if mode == "distributed":
                    cluster.worker(1)
                samples, jobs = run(cluster, archive, args)
                table += rows(mode, samples)
                notes.append(f"{mode}: jobs {jobs}; statuses: {status_counts(samples)}")
                locked_log = cluster.log("serve.log").count("database is locked")
                notes.append(f"{mode}: 'database is locked' in serve.log: {locked_log}")
            finally:
                cluster.close()
                if database is not None:
                    drop_database(database)
                    redis.Redis(db=REDIS_DB).flushdb()
    print(f"duration {args.duration:.0f} s, {args.uploaders} uploaders, {args.pollers} "
          f"pollers, a quick job every {args.submit_every:.0f} s")
    print("\n".join(table))
    print("\n".join(notes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
