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


# -- JSON bodies ---------------------------------------------------------------------------
#: nesting depth of a JSON body (objects and arrays); the deepest API body nests 3 levels
MAX_JSON_DEPTH = 32
INT64 = (1 << 63) - 1


class JsonRefused(ValueError):
    """A JSON body the service does not accept although Python's parser would."""


def _refuse_constant(name: str) -> float:
    raise JsonRefused(f"the non-finite number {name} is not allowed in JSON")


def _checked_int(text: str) -> int:
    if len(text.lstrip("-")) > 19 or abs(value := int(text)) > INT64:
        raise JsonRefused(f"the integer {text[:30]}{'…' if len(text) > 30 else ''} is beyond "
                          "64 bits")
    return value


def _checked_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise JsonRefused(f"the number {text[:30]} is too large (not a finite double)")
    return value


def _depth(value) -> int:
    deepest, todo = 0, [(value, 1)]
    while todo:
        item, level = todo.pop()
        if isinstance(item, dict | list):
            deepest = max(deepest, level)
            todo += [(v, level + 1) for v in (item.values() if isinstance(item, dict) else item)]
    return deepest


def strict_json(text: str | bytes):
    """Parse JSON refusing what Python's parser admits and the service must not store:
    ``NaN``/``Infinity`` (and numbers that overflow to them), integers beyond 64 bits,
    nesting deeper than :data:`MAX_JSON_DEPTH`. Raises :class:`JsonRefused` for those and
    ``ValueError`` for malformed JSON."""
    import json

    try:
        value = json.loads(text, parse_constant=_refuse_constant, parse_int=_checked_int,
                           parse_float=_checked_float)
    except RecursionError:
        raise JsonRefused(f"the JSON nests deeper than {MAX_JSON_DEPTH} levels") from None
    if _depth(value) > MAX_JSON_DEPTH:
        raise JsonRefused(f"the JSON nests deeper than {MAX_JSON_DEPTH} levels")
    return value


class JsonGuard:
    """ASGI middleware: a JSON request body is checked with :func:`strict_json` before
    any route sees it; a refused one answers 422 problem+json naming ``body``. Bodies are
    already capped (``api.uploads.body_limit``); malformed JSON is left to the route."""

    def __init__(self, app) -> None:
        self.app = app

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http" or not _is_json(scope):
            await self.app(scope, receive, send)
            return
        messages, body = [], b""
        while True:
            message = await receive()
            messages.append(message)
            if message["type"] != "http.request":
                break
            body += message.get("body", b"")
            if not message.get("more_body", False):
                break
        refusal = _refusal(body)
        if refusal is not None:
            from api.app import problem_response

            await problem_response(Unprocessable(refusal, field="body"))(scope, receive, send)
            return

        async def replay():
            return messages.pop(0) if messages else await receive()

        await self.app(scope, replay, send)


def _is_json(scope) -> bool:
    """A JSON body, or one without a type (FastAPI reads those as JSON too)."""
    content_type = dict(scope["headers"]).get(b"content-type", b"").split(b";")[0].strip()
    return (content_type in (b"", b"application/json") or content_type.endswith(b"+json")) \
        and scope.get("method") in ("POST", "PUT", "PATCH", "DELETE")


def _refusal(body: bytes) -> str | None:
    if not body.strip():
        return None
    try:
        strict_json(body)
    except JsonRefused as exc:
        return str(exc)
    except ValueError:
        return None  # malformed: the route's parser answers 422 with the position
    return None
