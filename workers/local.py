"""The local executor: a process pool that runs a job's units as they become ready.

The prepared data is written once to a temporary folder and memory-mapped by every worker
process (loaded once per process, never copied per unit). Units run on one BLAS thread
(see :func:`core.search.run_unit`), so results do not depend on the number of workers, and
they are keyed by content, so they do not depend on the order in which they finish.
"""

from __future__ import annotations

import multiprocessing
import os
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from core.preparation import PreparedData
from core.search import JobSpec, Stage, Unit, run_plan, run_unit

Progress = Callable[[str, int, int], None]

_worker: dict[str, Any] = {}


def _initialise(directory: str, spec: dict[str, Any]) -> None:
    _worker["data"] = PreparedData.load(directory)
    _worker["spec"] = JobSpec.from_dict(spec)


def _run(unit: dict[str, Any]) -> tuple[str, dict[str, Any], float]:
    start = time.perf_counter()
    record = run_unit(_worker["spec"], _worker["data"], Unit.from_dict(unit))
    return unit["key"], record, time.perf_counter() - start


class LocalExecutor:
    """Run a job on ``workers`` processes of this machine, reporting progress per unit."""

    def __init__(self, workers: int | None = None, progress: Progress | None = None) -> None:
        self.workers = workers or os.cpu_count() or 1
        self.progress = progress
        self.unit_seconds: dict[str, float] = {}

    def run(self, spec: JobSpec, data: PreparedData) -> tuple[dict, dict, dict[str, float]]:
        """The job result, the full history of records, and stage wall times (seconds)."""
        if self.workers < 1:
            raise ValueError("workers must be ≥ 1")
        stage_seconds: dict[str, float] = {}
        with tempfile.TemporaryDirectory(prefix="transient-job-") as directory:
            data.save(directory)
            context = multiprocessing.get_context("fork")
            with ProcessPoolExecutor(self.workers, mp_context=context, initializer=_initialise,
                                     initargs=(directory, spec.to_dict())) as pool:

                def map_units(stage: Stage) -> dict[str, dict[str, Any]]:
                    start = time.perf_counter()
                    records = self._map(pool, stage)
                    stage_seconds[stage.name] = time.perf_counter() - start
                    return records

                result, history = run_plan(spec, data, map_units)
        return result, history, stage_seconds

    def _map(self, pool: ProcessPoolExecutor, stage: Stage) -> dict[str, dict[str, Any]]:
        total, records = len(stage.units), {}
        if self.progress:
            self.progress(stage.name, 0, total)
        pending = {pool.submit(_run, u.to_dict()) for u in stage.units}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                key, record, seconds = future.result()
                records[key] = record
                self.unit_seconds[f"{stage.name}:{key}"] = seconds
            if self.progress:
                self.progress(stage.name, len(records), total)
        return records
