"""The embedded mode's executor: local processes that claim units from the database.

Each process runs :class:`workers.runner.UnitRunner` in a loop, polling for the next
claimable unit when idle; there is no broker, the database is the queue. Processes are
started with ``spawn`` (the service's threads and connections are not inherited), a dead
one is replaced, and a process whose parent died exits instead of running on.

Stopping: :meth:`LocalPool.stop` sets the shared stop event, and each process finishes
the unit it is running, then exits (terminated after a timeout). A process that gets
SIGTERM itself — ``systemd`` and ``kill -TERM -<pgid>`` signal the whole process group,
and so does :meth:`LocalPool.stop` after its timeout — hands its unit back at once
(pending, its delivery refunded) and exits. SIGINT is ignored: Ctrl+C reaches the whole
group, and the service then stops the pool the first way.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import threading
import time
from typing import Any

from api.settings import ServiceSettings

log = logging.getLogger("transient.pool")

#: how long an idle process waits before looking for work again
IDLE_POLL_S = 0.2


def _serve(settings: dict[str, Any], stop, parent: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from api.observability.logs import setup_logging

    from .runner import UnitRunner

    config = ServiceSettings(**settings)
    setup_logging(config.log_format, config.log_level)
    runner = UnitRunner(config)
    signal.signal(signal.SIGTERM, lambda signum, _frame: runner.request_stop(signum))
    try:
        while not stop.is_set() and not runner.stopping and os.getppid() == parent:
            try:
                ran = runner.execute()
            except Exception:
                log.exception("unit runner failed; continuing")
                ran = False
                time.sleep(1.0)
            if not ran:
                stop.wait(IDLE_POLL_S)
    finally:
        runner.close()


class LocalPool:
    """``size`` unit-runner processes on this machine, kept alive until :meth:`stop`."""

    def __init__(self, settings: ServiceSettings, size: int | None = None) -> None:
        self.settings = settings
        self.size = size or settings.pool_size
        self._context = multiprocessing.get_context("spawn")
        self._stop = self._context.Event()
        self._processes: list[Any] = []
        self._monitor: threading.Thread | None = None
        self._stopping = threading.Event()

    def _spawn(self):
        process = self._context.Process(
            target=_serve, args=(self.settings.model_dump(), self._stop, os.getpid()),
            name="transient-unit-runner", daemon=True)
        process.start()
        return process

    def start(self) -> None:
        self._processes = [self._spawn() for _ in range(self.size)]
        self._monitor = threading.Thread(target=self._watch, daemon=True, name="pool-monitor")
        self._monitor.start()

    def _watch(self) -> None:
        while not self._stopping.wait(1.0):
            for k, process in enumerate(self._processes):
                if not process.is_alive() and not self._stopping.is_set():
                    log.warning("unit runner %s exited (%s); starting another", process.pid,
                                process.exitcode)
                    self._processes[k] = self._spawn()

    @property
    def pids(self) -> list[int]:
        return [p.pid for p in self._processes]

    def request_stop(self) -> None:
        """Tell every process to exit after its current unit, and replace none of them;
        returns at once (safe in a signal handler: it only sets two events)."""
        self._stopping.set()
        self._stop.set()

    def stop(self, timeout_s: float = 30.0) -> None:
        """Let each process finish its unit, then stop it (terminate after ``timeout_s``:
        a terminated process hands its unit back)."""
        self.request_stop()
        deadline = time.monotonic() + timeout_s
        for process in self._processes:
            process.join(max(0.0, deadline - time.monotonic()))
            if process.is_alive():
                process.terminate()
                process.join(5)
