"""Bounds on what one request, key or workspace may ask of the shared service.

Every check here is cheap (a header line, a count, one aggregate query) and runs before
the heavy work it guards, so a request over a bound is refused at once:

- channels per dataset (``TRANSIENT_MAX_CHANNELS``): dataset creation, and an upload's
  column count read from the file's header (CSV first line, NPZ array header, Parquet
  footer) before the file is parsed;
- events per recording (``TRANSIENT_MAX_EVENTS_PER_RECORDING``): upload, import, PATCH;
- units per job (``TRANSIENT_MAX_UNITS_PER_JOB``): counted from the spec
  (:func:`core.search.max_units`) before anything is built;
- queued + running jobs per workspace (``TRANSIENT_MAX_QUEUED_JOBS``): 429 with
  ``Retry-After``;
- stored bytes per workspace (``TRANSIENT_MAX_WORKSPACE_BYTES``): 413 naming the quota;
- requests per key (``TRANSIENT_RATE_LIMIT_PER_S``, ``TRANSIENT_RATE_LIMIT_BURST``): a
  token bucket per key in each API process, 429 with ``Retry-After``.

JSON bodies (non-finite numbers, integers beyond 64 bits, deep nesting) are checked by
:mod:`api.strict_json`.
"""

from __future__ import annotations

import math
import threading
import time
import zipfile
from pathlib import Path

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from api.db import Job, Recording
from api.errors import PayloadTooLarge, Problem, Unprocessable
from api.storage import ArtifactStore

#: bytes of a CSV header line read to count its columns
HEADER_PEEK_BYTES = 1 << 20


class TooManyRequests(Problem):
    """429 with the seconds to wait in ``Retry-After`` (``retry_after`` in the body)."""

    status, title = 429, "Too many requests"

    def __init__(self, detail: str, *, retry_after: int, **extra) -> None:
        super().__init__(detail, retry_after=retry_after, **extra)
        self.retry_after = retry_after


# -- channels and events -------------------------------------------------------------------
def check_channels(n_channels: int, settings, *, file: str | None = None) -> None:
    """422 naming ``channels`` when a dataset or recording has more than the limit."""
    if n_channels > settings.max_channels:
        raise Unprocessable(
            f"{n_channels} channels exceed the limit of {settings.max_channels} channels "
            "per dataset (TRANSIENT_MAX_CHANNELS)", field="channels", file=file,
            limit="max_channels")


def check_events(n_events: int, settings, *, field: str = "events",
                 file: str | None = None) -> None:
    """422 naming ``events`` when one recording would hold more events than the limit."""
    if n_events > settings.max_events_per_recording:
        raise Unprocessable(
            f"{n_events} events exceed the limit of {settings.max_events_per_recording} "
            "events per recording (TRANSIENT_MAX_EVENTS_PER_RECORDING)", field=field,
            file=file, limit="max_events_per_recording")


def check_recording(settings, rec, file: str) -> None:
    """A parsed recording's channels and events against the limits (e.g. in an import)."""
    check_channels(len(rec.channels), settings, file=file)
    check_events(len(rec.events), settings, file=file)


def peek_channels(path: Path, suffix: str) -> int | None:
    """The fewest channels an upload can hold, from its header alone (CSV and Parquet: the
    columns but one, which may be time; NPZ: the columns of ``data``), or None when the
    format does not say cheaply (bags: their channels are fixed by the message types)."""
    try:
        if suffix == ".csv":
            with path.open("rb") as handle:
                line = handle.readline(HEADER_PEEK_BYTES).decode("utf-8", "replace")
            return max(line.count(d) for d in (",", ";", "\t"))
        if suffix == ".npz":
            return _npz_columns(path)
        if suffix == ".parquet":
            import pyarrow.parquet as pq

            return pq.ParquetFile(path).metadata.num_columns - 1
    except Exception:  # a file the header does not describe: its parser says why
        return None
    return None


def _npz_columns(path: Path) -> int | None:
    import numpy as np

    with zipfile.ZipFile(path) as archive, archive.open("data.npy") as member:
        version = np.lib.format.read_magic(member)
        read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                else np.lib.format.read_array_header_2_0)
        shape, _, _ = read(member)
    return int(shape[1]) if len(shape) == 2 else None


def check_upload(settings, upload, fields: dict[str, str], suffix: str) -> None:
    """An upload's columns and events against the limits, before it is parsed."""
    channels = peek_channels(Path(upload.temp_path), suffix)
    if channels is not None:
        check_channels(channels, settings, file=upload.filename)
    check_events(_count_json_list(fields.get("events")), settings)


def _count_json_list(text: str | None) -> int:
    """Entries of a JSON list field, counted without trusting it (0 if not a list)."""
    import json

    if text is None or not text.strip():
        return 0
    try:
        value = json.loads(text)
    except (ValueError, RecursionError):
        return 0  # the upload's own parser answers with the exact error
    return len(value) if isinstance(value, list) else 0


# -- jobs ----------------------------------------------------------------------------------
def check_job_units(spec, n_channels: int, limit: int) -> int:
    """The most units of the job (counted, not built); 422 over ``limit``."""
    from core.search import max_units

    count = max_units(spec, n_channels)
    if count > limit:
        raise Unprocessable(
            f"the job would have up to {count} units, more than the limit of "
            f"{limit} units per job (TRANSIENT_MAX_UNITS_PER_JOB); "
            "lower stage_settings.max_channels, the grids or the sweep, or use fewer "
            "channels", field="stage_settings", limit="max_units_per_job", units=count)
    return count


def check_job_queue(session: Session, workspace_id: str, settings) -> None:
    """429 with ``Retry-After`` when the workspace has its limit of unfinished jobs."""
    unfinished = session.scalar(select(func.count()).select_from(Job).where(
        Job.workspace_id == workspace_id, Job.status.in_(("queued", "running"))))
    if unfinished >= settings.max_queued_jobs:
        raise TooManyRequests(
            f"the workspace has {unfinished} queued or running jobs, the limit "
            f"(TRANSIENT_MAX_QUEUED_JOBS={settings.max_queued_jobs}); submit again when "
            "one has ended", retry_after=settings.queue_retry_after_s,
            limit="max_queued_jobs")


# -- storage -------------------------------------------------------------------------------
def stored_bytes(session: Session, store: ArtifactStore, workspace_id: str) -> int:
    """Bytes the workspace's recordings hold in the store (raw uploads and arrays, each
    content counted once)."""
    rows = session.execute(select(Recording.sha256, Recording.array_sha256)
                           .where(Recording.workspace_id == workspace_id)).all()
    digests = {d for row in rows for d in row}
    total = 0
    for digest in digests:
        try:
            total += store.path_of(digest).stat().st_size
        except (OSError, ValueError):
            continue
    return total


def check_storage(session: Session, store: ArtifactStore, workspace_id: str,
                  incoming: int, settings) -> None:
    """413 naming the quota when ``incoming`` more bytes would exceed it. The array an
    upload becomes is about as large as the upload again, so both count."""
    quota = settings.max_workspace_bytes
    used = stored_bytes(session, store, workspace_id)
    if used + 2 * incoming > quota:
        raise PayloadTooLarge(
            f"the workspace stores {used} bytes; this upload would pass its quota of "
            f"{quota} bytes (TRANSIENT_MAX_WORKSPACE_BYTES)", limit="max_workspace_bytes",
            quota=quota, used=used)


# -- request rate --------------------------------------------------------------------------
class RateLimiter:
    """A token bucket per key: ``rate`` requests a second, bursts of ``burst``.

    In-process: each API process keeps its own buckets, so N processes admit N times the
    rate (size the settings per process). ``rate`` 0 disables the limit."""

    def __init__(self, rate: float, burst: int, *, clock=time.monotonic) -> None:
        self.rate, self.burst, self.clock = rate, burst, clock
        self._buckets: dict[str, tuple[float, float]] = {}
        self._lock = threading.Lock()

    def take(self, key: str) -> float:
        """Take one token for ``key``: 0.0 if admitted, else the seconds until a token."""
        if self.rate <= 0:
            return 0.0
        now = self.clock()
        with self._lock:
            tokens, then = self._buckets.get(key, (float(self.burst), now))
            tokens = min(float(self.burst), tokens + (now - then) * self.rate)
            if tokens >= 1.0:
                self._buckets[key] = (tokens - 1.0, now)
                return 0.0
            self._buckets[key] = (tokens, now)
            if len(self._buckets) > 100_000:  # forget idle keys: the map stays bounded
                self._buckets = {k: v for k, v in self._buckets.items() if now - v[1] < 60}
            return (1.0 - tokens) / self.rate


def check_rate(limiter: RateLimiter | None, key: str) -> None:
    """429 with ``Retry-After`` when ``key`` has used its requests for now."""
    if limiter is None:
        return
    wait = limiter.take(key)
    if wait > 0:
        raise TooManyRequests(
            f"too many requests with this key: at most {limiter.rate:g} a second "
            f"(bursts of {limiter.burst}; TRANSIENT_RATE_LIMIT_PER_S)",
            retry_after=max(1, math.ceil(wait)), limit="rate_limit_per_s")
