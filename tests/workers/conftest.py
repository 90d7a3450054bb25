"""Fixtures of the distributed tests: PostgreSQL scratch databases (shared with the API
tests), the simulated snap dataset as a folder and a zip, and `transient train`'s result
on it — the reference every executor must reproduce byte for byte (timings aside)."""

from __future__ import annotations

import json
import os
import subprocess
import uuid
from pathlib import Path

import pytest
import redis

from tests.api.conftest import postgres_admin_url, postgres_databases  # noqa: F401
from tests.api.helpers import TRANSIENT

from .cluster import Cluster, zip_folder


@pytest.fixture(scope="session")
def snap_folder(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("datasets") / "snap"
    subprocess.run([TRANSIENT, "simulate", "--motion", "snap", "--out", str(folder)],
                   check=True, capture_output=True)
    return folder


@pytest.fixture(scope="session")
def snap_zip(snap_folder, tmp_path_factory) -> Path:
    return zip_folder(snap_folder, tmp_path_factory.mktemp("zips") / "snap.zip")


@pytest.fixture(scope="session")
def train_result(snap_folder, tmp_path_factory) -> dict:
    """`transient train --profile quick` on the snap folder (the local executor)."""
    out = tmp_path_factory.mktemp("train") / "summary.json"
    subprocess.run([TRANSIENT, "train", str(snap_folder), "--event", "snap", "--profile",
                    "quick", "--workers", "2", "--json", str(out)], check=True,
                   capture_output=True)
    return json.loads(out.read_text())


SHARED_REDIS = "redis://127.0.0.1:6379"


def _shared_broker() -> str:
    """A fresh database number on the shared Redis (127.0.0.1:6379), flushed.

    Under pytest-xdist each worker process draws from its own numbers (gw0: 1–7, gw1: 8–14),
    so two tests running at once never flush each other's broker."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    if worker.startswith("gw"):
        index, count = int(worker[2:]), int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
        span = max(1, 15 // count)
        db = 1 + index * span + uuid.uuid4().int % span
    else:
        db = 1 + uuid.uuid4().int % 15
    client = redis.Redis.from_url(f"{SHARED_REDIS}/{db}")
    client.ping()  # fails (never skips) when Redis is down
    client.flushdb()
    return f"{SHARED_REDIS}/{db}"


@pytest.fixture
def database(postgres_databases):  # noqa: F811 (the fixture imported above)
    url = postgres_databases.create()
    yield url
    postgres_databases.drop(url)


@pytest.fixture
def cluster(tmp_path, database):
    """``make(broker_url=None, **env)``: a served Cluster on this test's PostgreSQL database
    and the shared Redis (or ``broker_url``); every one is closed at the end."""
    made: list[Cluster] = []

    def make(broker_url: str | None = None, **env: str) -> Cluster:
        c = Cluster(tmp_path / f"c{len(made)}", database, broker_url or _shared_broker(),
                    **env)
        made.append(c)
        return c.serve()

    yield make
    for c in made:
        c.close()
