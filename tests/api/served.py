"""A real ``transient serve`` for the remote tests: on a free port, its log in a file (a
pipe nobody reads would fill up and stall it), with the key it wrote."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx

from tests.api.helpers import TRANSIENT, free_port


@dataclass
class Served:
    url: str
    key: str
    data_dir: Path
    port: int
    process: subprocess.Popen

    @property
    def env(self) -> dict[str, str]:
        """An environment for the remote commands against this service."""
        return {**_clean(), "TRANSIENT_URL": self.url, "TRANSIENT_API_KEY": self.key,
                "COLUMNS": "200"}


def _clean() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if not k.upper().startswith("TRANSIENT_")}


def launch(data_dir: Path, port: int, env: dict[str, str] | None = None) -> Served:
    data_dir.mkdir(parents=True, exist_ok=True)
    log = (data_dir / "serve.log").open("a")
    process = subprocess.Popen([TRANSIENT, "serve", "--port", str(port), "--data-dir",
                                str(data_dir)], stdout=log, stderr=log,
                               env={**_clean(), **(env or {})})
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 180  # a loaded machine can take a minute
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise AssertionError(f"serve exited: {(data_dir / 'serve.log').read_text()}")
        try:
            if httpx.get(f"{url}/healthz", timeout=1).status_code == 200:
                key = (data_dir / "api-key").read_text().strip()
                return Served(url, key, data_dir, port, process)
        except httpx.TransportError:
            time.sleep(0.2)
    process.kill()
    raise AssertionError("serve did not come up within 180 s")


def halt(served: Served, sig: int = signal.SIGTERM) -> None:
    served.process.send_signal(sig)
    try:
        served.process.wait(60)
    except subprocess.TimeoutExpired:
        served.process.kill()
        served.process.wait()


@contextmanager
def serving(data_dir: Path, env: dict[str, str] | None = None) -> Iterator[Served]:
    served = launch(data_dir, free_port(), env)
    try:
        yield served
    finally:
        halt(served)
