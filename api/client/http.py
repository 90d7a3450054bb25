"""The client's HTTP layer: authentication, problems as :class:`ApiError`, retries where
they are safe, and files streamed both ways.

Retries (``retries`` more attempts, waiting ``backoff_s`` × 2^attempt, or the server's
``Retry-After`` up to :data:`MAX_WAIT_S`):

- a connection that could not be made (nothing was sent): any request;
- 429 (the server refused before doing anything): any request;
- other transport errors, 502, 503, 504: idempotent requests only — GET, PUT, DELETE,
  and the uploads, which the server makes idempotent by content (the same bytes again
  answer 200 with what it stored the first time). Submitting a job or creating a
  dataset is never retried.
"""

from __future__ import annotations

import hashlib
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

import httpx

from api.errors import PROBLEM_JSON

#: the statuses a request is retried on (see the module docstring for which requests)
RETRY_STATUSES = frozenset({429, 502, 503, 504})
#: the longest wait between two attempts, whatever ``Retry-After`` says
MAX_WAIT_S = 60.0
_CHUNK = 1 << 20

Progress = Callable[[int, int | None], None]
"""Called with (bytes so far, total bytes or None) while a file streams."""


class ApiError(Exception):
    """The service answered with an error: a problem (RFC 9457) or another non-2xx.

    ``status``, ``title`` and ``detail`` are always set; ``field``, ``file``, ``row`` and
    ``column`` name where the problem is when the service said so; ``problem`` is the
    whole problem body (e.g. ``existing_id`` of a 409), ``method`` and ``url`` the request."""

    def __init__(self, status: int, title: str, detail: str, *, field: str | None = None,
                 file: str | None = None, row: int | None = None, column: str | None = None,
                 problem: dict[str, Any] | None = None, method: str = "", url: str = "",
                 ) -> None:
        super().__init__(detail)
        self.status, self.title, self.detail = status, title, detail
        self.field, self.file, self.row, self.column = field, file, row, column
        self.problem = problem or {}
        self.method, self.url = method, url

    @classmethod
    def from_response(cls, response: httpx.Response) -> ApiError:
        body: dict[str, Any] = {}
        if response.headers.get("content-type", "").split(";")[0].strip() in (
                PROBLEM_JSON, "application/json"):
            try:
                parsed = response.json()
                body = parsed if isinstance(parsed, dict) else {}
            except ValueError:
                body = {}
        title = str(body.get("title") or response.reason_phrase or "error")
        detail = str(body.get("detail") or response.text[:500] or title)
        return cls(response.status_code, title, detail, field=body.get("field"),
                   file=body.get("file"), row=body.get("row"), column=body.get("column"),
                   problem=body, method=response.request.method,
                   url=str(response.request.url))

    def __str__(self) -> str:
        where = ", ".join(f"{k} {v}" for k, v in (("file", self.file), ("row", self.row),
                                                   ("column", self.column),
                                                   ("field", self.field)) if v is not None)
        return f"{self.status} {self.title}: {self.detail}" + (f" ({where})" if where else "")


class ProgressFile:
    """A binary file that reports how much of it has been read (httpx streams multipart
    files by reading them in chunks, and rewinds them before each attempt)."""

    def __init__(self, handle: BinaryIO, progress: Progress | None) -> None:
        self._handle, self._progress = handle, progress
        self.name = getattr(handle, "name", "upload")
        self.total = os.fstat(handle.fileno()).st_size
        self._read = 0

    def fileno(self) -> int:
        return self._handle.fileno()

    def tell(self) -> int:
        return self._handle.tell()

    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        position = self._handle.seek(offset, whence)
        self._read = position
        return position

    def read(self, size: int = -1) -> bytes:
        chunk = self._handle.read(size)
        self._read += len(chunk)
        if self._progress is not None:
            self._progress(self._read, self.total)
        return chunk


def _wait_s(response: httpx.Response | None, attempt: int, backoff_s: float) -> float:
    if response is not None:
        retry_after = response.headers.get("retry-after", "")
        if retry_after.strip().isdigit():
            return min(float(retry_after), MAX_WAIT_S)
    return min(backoff_s * 2 ** attempt, MAX_WAIT_S)


class Http:
    """An httpx client with the service's key, error mapping and retries."""

    def __init__(self, url: str, key: str | None, *, timeout: float, retries: int,
                 backoff_s: float, transport: httpx.BaseTransport | None = None) -> None:
        headers = {"Authorization": f"Bearer {key}"} if key else {}
        self.client = httpx.Client(base_url=url.rstrip("/"), headers=headers,
                                   timeout=timeout, transport=transport)
        self.retries, self.backoff_s = retries, backoff_s

    def close(self) -> None:
        self.client.close()

    def request(self, method: str, path: str, *, idempotent: bool | None = None,
                expect: tuple[int, ...] = (200,), **kwargs: Any) -> httpx.Response:
        """Send (with retries as the module says); an answer outside ``expect`` raises
        :class:`ApiError`. ``idempotent`` defaults to the method's own."""
        if idempotent is None:
            idempotent = method in ("GET", "HEAD", "PUT", "DELETE")
        response = self._attempts(lambda: self.client.request(method, path, **kwargs),
                                  idempotent)
        if response.status_code not in expect:
            raise ApiError.from_response(response)
        return response

    def _attempts(self, send: Callable[[], httpx.Response],
                  idempotent: bool) -> httpx.Response:
        for attempt in range(self.retries + 1):
            last = attempt == self.retries
            try:
                response = send()
            except (httpx.ConnectError, httpx.ConnectTimeout):
                if last:
                    raise
                time.sleep(_wait_s(None, attempt, self.backoff_s))
                continue
            except httpx.TransportError:
                if last or not idempotent:
                    raise
                time.sleep(_wait_s(None, attempt, self.backoff_s))
                continue
            status = response.status_code
            if last or status not in RETRY_STATUSES or (status != 429 and not idempotent):
                return response
            time.sleep(_wait_s(response, attempt, self.backoff_s))
        raise AssertionError("unreachable")  # the last attempt returns or raises

    def download(self, path: str, out: Path, *, progress: Progress | None = None,
                 ) -> httpx.Headers:
        """Stream a GET's body into ``out`` (written beside it, then renamed: a failed
        download leaves no partial file). When the answer's ``ETag`` is a sha256, the
        bytes must match it. Returns the answer's headers."""
        out = Path(out)
        partial = out.with_name(f".{out.name}.partial")
        for attempt in range(self.retries + 1):
            try:
                return self._download_once(path, out, partial, progress)
            except (httpx.TransportError, CorruptDownload):
                partial.unlink(missing_ok=True)
                if attempt == self.retries:
                    raise
                time.sleep(_wait_s(None, attempt, self.backoff_s))
        raise AssertionError("unreachable")

    def _download_once(self, path: str, out: Path, partial: Path,
                       progress: Progress | None) -> httpx.Headers:
        with self.client.stream("GET", path) as response:
            if response.status_code != 200:
                response.read()
                raise ApiError.from_response(response)
            total = int(response.headers.get("content-length", 0)) or None
            digest, count = hashlib.sha256(), 0
            with partial.open("wb") as handle:
                for chunk in response.iter_bytes(_CHUNK):
                    handle.write(chunk)
                    digest.update(chunk)
                    count += len(chunk)
                    if progress is not None:
                        progress(count, total)
            etag = response.headers.get("etag", "").strip('"')
            if len(etag) == 64 and etag != digest.hexdigest():
                raise CorruptDownload(f"{path}: received bytes do not match the ETag")
            partial.replace(out)
            return response.headers


class CorruptDownload(OSError):
    """A download whose bytes do not match their ETag (retried, then raised)."""
