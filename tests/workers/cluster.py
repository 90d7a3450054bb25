"""Real processes for the distributed tests: ``transient serve``, ``transient worker``s,
a private ``redis-server`` where a test must stop and restart it, and a dataset.

Every process is a real subprocess of the installed console script; workers run in their
own session so that a test can SIGKILL a whole worker (its Celery main process and its
pool child) the way a machine dies.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time
import zipfile
from pathlib import Path

import httpx
import psycopg
import redis
from sqlalchemy.engine import make_url

from tests.api.helpers import TRANSIENT, free_port

FINAL = ("succeeded", "failed", "cancelled")
#: fast fault handling for tests: short leases, quick redispatch of lost messages
FAST = {"TRANSIENT_LEASE_S": "3", "TRANSIENT_REDISPATCH_AFTER_S": "3",
        "TRANSIENT_RELAY_INTERVAL_S": "0.5", "TRANSIENT_UNIT_TIME_LIMIT_S": "120",
        "TRANSIENT_VISIBILITY_TIMEOUT_S": "600"}


def clean_environment() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if not k.upper().startswith("TRANSIENT_")}


def zip_folder(folder: Path, out: Path) -> Path:
    with zipfile.ZipFile(out, "w") as archive:
        for path in sorted(folder.iterdir()):
            archive.write(path, path.name)
    return out


def without_timings(result: dict) -> str:
    """The search's result as canonical JSON, without its timings and its registration
    (``model``: the version number depends on what ran before, not on the search)."""
    return json.dumps({k: v for k, v in result.items() if k not in ("timings", "model")},
                      sort_keys=True)


class RedisServer:
    """A redis-server of our own on a free port (never the shared one), stoppable."""

    def __init__(self, directory: Path) -> None:
        self.port = free_port()
        self.directory = directory
        self.process: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def start(self) -> RedisServer:
        self.process = subprocess.Popen(
            [shutil.which("redis-server") or "redis-server", "--port", str(self.port),
             "--bind", "127.0.0.1", "--save", "", "--appendonly", "no",
             "--dir", str(self.directory)], stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL)
        client = redis.Redis(port=self.port)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            try:
                client.ping()
                return self
            except redis.ConnectionError:
                time.sleep(0.05)
        raise AssertionError("redis-server did not start")

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
            self.process.wait(10)


class Cluster:
    """One service (PostgreSQL + a broker) and its workers, all real processes."""

    def __init__(self, root: Path, database_url: str | None, broker_url: str | None,
                 **env: str) -> None:
        self.root = root
        root.mkdir(parents=True, exist_ok=True)
        self.database_url = database_url
        self.env = clean_environment() | FAST | env | {
            "TRANSIENT_DATA_DIR": str(root / "data"),
            "TRANSIENT_ARTIFACTS_DIR": str(root / "artifacts")}
        if database_url:
            self.env["TRANSIENT_DATABASE_URL"] = database_url
        if broker_url:
            self.env["TRANSIENT_BROKER_URL"] = broker_url
        self.processes: list[subprocess.Popen] = []
        self.workers: list[subprocess.Popen] = []
        self.port = free_port()
        self.client: httpx.Client | None = None

    def _spawn(self, args: list[str], log: str, env: dict[str, str] | None = None,
               ) -> subprocess.Popen:
        handle = (self.root / log).open("w")
        process = subprocess.Popen([TRANSIENT, *args], env=env or self.env, stdout=handle,
                                   stderr=subprocess.STDOUT, start_new_session=True)
        self.processes.append(process)
        return process

    def serve(self) -> Cluster:
        process = self._spawn(["serve", "--port", str(self.port)], "serve.log")
        base = f"http://127.0.0.1:{self.port}"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            assert process.poll() is None, self.log("serve.log")
            try:
                if httpx.get(f"{base}/healthz", timeout=1).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.2)
        key = (self.root / "data" / "api-key").read_text().strip()
        self.client = httpx.Client(base_url=base, timeout=120,
                                   headers={"Authorization": f"Bearer {key}"})
        return self

    def worker(self, concurrency: int = 1, **env: str) -> subprocess.Popen:
        name = f"worker{len(self.workers) + 1}.log"
        process = self._spawn(["worker", "--concurrency", str(concurrency), "--loglevel",
                               "info"], name, self.env | env)
        self.workers.append(process)
        deadline = time.monotonic() + 60
        while "ready." not in self.log(name):
            assert process.poll() is None, self.log(name)
            assert time.monotonic() < deadline, self.log(name)
            time.sleep(0.2)
        return process

    @staticmethod
    def kill(process: subprocess.Popen) -> None:
        """SIGKILL the process and everything in its session (a Celery worker's children)."""
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        process.wait(10)

    def log(self, name: str) -> str:
        path = self.root / name
        return path.read_text(errors="replace") if path.exists() else ""

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
        for process in reversed(self.processes):
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGTERM)
        for process in self.processes:
            try:
                process.wait(20)
            except subprocess.TimeoutExpired:
                self.kill(process)

    # -- the HTTP flow -------------------------------------------------------------------
    def import_dataset(self, archive: Path, name: str) -> str:
        created = self.client.post("/v1/datasets", json={"name": name})
        assert created.status_code == 201, created.text
        dataset_id = created.json()["id"]
        with archive.open("rb") as handle:
            done = self.client.post(f"/v1/datasets/{dataset_id}/import",
                                    files={"file": ("data.zip", handle, "application/zip")})
        assert done.status_code == 201, done.text
        return dataset_id

    def submit(self, dataset_id: str, **body) -> str:
        answer = self.client.post("/v1/jobs", json={"dataset_id": dataset_id, "event": "snap",
                                                    "profile": "quick", **body})
        assert answer.status_code == 202, answer.text
        assert answer.headers["location"] == f"/v1/jobs/{answer.json()['id']}"
        return answer.json()["id"]

    def job(self, job_id: str) -> dict:
        answer = self.client.get(f"/v1/jobs/{job_id}")
        assert answer.status_code == 200, answer.text
        return answer.json()

    def wait(self, job_id: str, until=lambda job: job["status"] in FINAL,
             timeout_s: float = 240) -> dict:
        deadline = time.monotonic() + timeout_s
        while True:
            job = self.job(job_id)
            if until(job):
                return job
            assert time.monotonic() < deadline, (job, self.log("serve.log")[-3000:])
            time.sleep(0.2)

    def result(self, job_id: str) -> dict:
        answer = self.client.get(f"/v1/jobs/{job_id}/results")
        assert answer.status_code == 200, answer.text
        return answer.json()

    # -- the database, seen from outside ---------------------------------------------------
    def sql(self, query: str, *params) -> list[tuple]:
        conninfo = make_url(self.database_url).set(drivername="postgresql")
        with psycopg.connect(conninfo.render_as_string(hide_password=False),
                             autocommit=True) as conn:
            cursor = conn.execute(query, params)
            return cursor.fetchall() if cursor.description else []
