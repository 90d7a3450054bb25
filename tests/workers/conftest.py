"""Fixtures of the distributed tests: PostgreSQL scratch databases (shared with the API
tests), the simulated snap dataset as a folder and a zip, and `transient train`'s result
on it — the reference every executor must reproduce byte for byte (timings aside)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from tests.api.conftest import postgres_admin_url, postgres_databases  # noqa: F401
from tests.api.helpers import TRANSIENT

from .cluster import zip_folder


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
