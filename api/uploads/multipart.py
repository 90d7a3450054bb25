"""A bounded, streaming ``multipart/form-data`` parser over an ASGI body stream.

Built on python-multipart's low-level :class:`python_multipart.MultipartParser` callbacks;
Starlette's ``request.form()`` is not used because its limits are per part and it keeps
no total-body cap. Every limit is enforced as the bytes arrive (``Content-Length`` is
only used to refuse early, never trusted as the count)::

    async with parse_form(request, store=store, file_fields={"file"}) as form:
        up = form.files["file"]          # UploadedFile: temp_path, sha256, size, ...
        blob = await anyio.to_thread.run_sync(store.commit_temp, up.temp_path, up.sha256)
        ...                              # then commit the DB row
    # on leaving the block every temp file not committed is deleted

Statuses (each a :class:`api.errors.Problem`, rendered as problem+json):

=====================================================  ======
no/other Content-Type (e.g. ``application/json``)       415
malformed Content-Type, missing or invalid boundary    400
malformed body, truncated body, preamble too long      400
a part header > max_header_size, > max_header_count    400
part without ``Content-Disposition: form-data; name``  400
duplicate part name; a file in a non-file field        400
non-UTF-8 field value; unsupported transfer encoding   400
``Content-Length`` or bytes received > max_body_bytes  413
more parts than max_parts                              413
a field > max_field_bytes, all fields > max_fields…    413
a file > max_file_bytes                                413
=====================================================  ======

Too many parts is 413 (like every other quantitative limit: the request is larger than
the server will process), malformed syntax is 400. Parsing stops at the first violation
without reading the rest of the body, so memory and time stay bounded by one chunk plus
the field limits. Bytes after the closing boundary (the epilogue) are not read.

A part named in ``file_fields`` is streamed to disk whether or not it carries a
``filename`` (so a declared file can never be buffered in memory); a part with a
``filename`` under any other name is refused. A preamble may only be blank lines:
python-multipart rejects preamble text (RFC 2046 allows it; no real client sends one).
"""

from __future__ import annotations

import contextlib
import hashlib
import re
from collections.abc import AsyncIterable, AsyncIterator, Collection
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

from python_multipart.exceptions import FormParserError
from python_multipart.multipart import MultipartParser, parse_options_header

from api.errors import PayloadTooLarge, Problem, UnsupportedMediaType

if TYPE_CHECKING:
    from starlette.requests import Request

    from api.storage import ArtifactStore

FORM_DATA = b"multipart/form-data"
_MEDIA_TYPE = re.compile(rb"[!#$%&'*+.^_`|~0-9A-Za-z-]+/[!#$%&'*+.^_`|~0-9A-Za-z-]+")
# RFC 2046 §5.1.1: 1-70 bchars, not ending in a space
_BOUNDARY = re.compile(rb"[0-9A-Za-z'()+_,\-./:=? ]{0,69}[0-9A-Za-z'()+_,\-./:=?]")
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")
_IDENTITY_ENCODINGS = {"7bit", "8bit", "binary"}


class MalformedForm(Problem):
    status, title = 400, "Malformed multipart body"


@dataclass(frozen=True)
class FormLimits:
    """Caps for one request; every one is checked while the body streams in."""

    max_body_bytes: int = 512 * 1024 * 1024
    """All bytes of the body, preamble and part headers included."""
    max_file_bytes: int | None = None
    """Bytes of one file part; ``None`` means ``max_body_bytes``."""
    max_parts: int = 64
    max_field_bytes: int = 64 * 1024
    """One non-file field (fields are kept in memory)."""
    max_fields_bytes: int = 1024 * 1024
    """All non-file fields together."""
    max_preamble_bytes: int = 1024
    """Bytes before the first boundary (checked at chunk granularity)."""
    max_header_count: int = 8
    max_header_size: int = 4096 + 128


@dataclass(frozen=True)
class UploadedFile:
    """A file part streamed to ``temp_path`` (in the store's tmp dir) and hashed.

    ``filename`` is the client's name, kept only as metadata (base name, control
    characters removed, at most 255 characters); it never names a file on disk.
    """

    temp_path: Path
    sha256: str
    size: int
    filename: str | None
    content_type: str | None


@dataclass(frozen=True)
class ParsedForm:
    fields: dict[str, str]
    files: dict[str, UploadedFile]


def _decode(raw: bytes) -> str:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _clean_filename(raw: bytes) -> str | None:
    name = _decode(raw).replace("\\", "/").rsplit("/", 1)[-1]
    name = _CONTROL.sub("", name).strip()[:255]
    return name or None


def form_boundary(content_type: str | None) -> bytes:
    """The boundary of a ``multipart/form-data`` Content-Type; 415 or 400 otherwise."""
    if content_type is None or not content_type.strip():
        raise UnsupportedMediaType("expected a multipart/form-data body; no Content-Type given")
    try:
        media_type, params = parse_options_header(content_type)
    except Exception:  # defensive: any parse failure is the client's malformed header
        raise Problem(f"malformed Content-Type {content_type[:200]!r}") from None
    if not _MEDIA_TYPE.fullmatch(media_type):
        raise Problem(f"malformed Content-Type {content_type[:200]!r}")
    if media_type != FORM_DATA:
        raise UnsupportedMediaType(
            f"expected a multipart/form-data body, got {media_type.decode('latin-1')!r}")
    boundary = params.get(b"boundary")
    if not boundary:
        raise Problem("multipart/form-data Content-Type has no boundary parameter")
    if not _BOUNDARY.fullmatch(boundary):
        raise Problem("multipart/form-data boundary is not 1-70 valid characters (RFC 2046)")
    return boundary


def _check_content_length(content_length: str | None, max_body_bytes: int) -> None:
    if content_length is None:
        return
    value = content_length.strip()
    if not value.isascii() or not value.isdigit():
        raise Problem(f"malformed Content-Length {content_length[:40]!r}")
    if int(value) > max_body_bytes:
        raise PayloadTooLarge(f"request body of {int(value)} bytes exceeds the limit of "
                              f"{max_body_bytes} bytes", limit=max_body_bytes)


class _FormBuilder:
    """The parser's callbacks: part bookkeeping, limits, temp files, hashing."""

    def __init__(self, store: ArtifactStore, file_fields: Collection[str],
                 limits: FormLimits) -> None:
        self.store, self.file_fields, self.limits = store, frozenset(file_fields), limits
        self.max_file_bytes = (limits.max_body_bytes if limits.max_file_bytes is None
                               else limits.max_file_bytes)
        self.fields: dict[str, str] = {}
        self.files: dict[str, UploadedFile] = {}
        self.temps: list[Path] = []  # every temp file created, for cleanup
        self.parts = 0
        self.fields_bytes = 0
        self.done = False
        self._reset_part()

    def _reset_part(self) -> None:
        self.header_name = bytearray()
        self.header_value = bytearray()
        self.headers: dict[str, bytes] = {}
        self.name: str | None = None
        self.value: bytearray | None = None
        self.out: BinaryIO | None = None
        self.temp: Path | None = None
        self.digest = hashlib.sha256()
        self.size = 0
        self.filename: str | None = None
        self.content_type: str | None = None

    def callbacks(self) -> dict:
        return {
            "on_part_begin": self.on_part_begin,
            "on_header_field": self.on_header_field,
            "on_header_value": self.on_header_value,
            "on_header_end": self.on_header_end,
            "on_headers_finished": self.on_headers_finished,
            "on_part_data": self.on_part_data,
            "on_part_end": self.on_part_end,
            "on_end": self.on_end,
        }

    # -- callbacks ----------------------------------------------------------------------

    def on_part_begin(self) -> None:
        self.parts += 1
        if self.parts > self.limits.max_parts:
            raise PayloadTooLarge(f"multipart body has more than {self.limits.max_parts} parts",
                                  limit=self.limits.max_parts)
        self._reset_part()

    def on_header_field(self, data: bytes, start: int, end: int) -> None:
        self.header_name += data[start:end]

    def on_header_value(self, data: bytes, start: int, end: int) -> None:
        self.header_value += data[start:end]

    def on_header_end(self) -> None:
        self.headers[self.header_name.decode("latin-1").lower()] = bytes(self.header_value)
        self.header_name, self.header_value = bytearray(), bytearray()

    def on_headers_finished(self) -> None:
        disposition = self.headers.get("content-disposition")
        if disposition is None:
            raise MalformedForm(f"part {self.parts} has no Content-Disposition header")
        kind, options = parse_options_header(disposition)
        raw_name = options.get(b"name")
        if kind != b"form-data" or not raw_name:
            raise MalformedForm(
                f"part {self.parts} is not 'Content-Disposition: form-data; name=...'")
        name = self.name = _decode(raw_name)
        if name in self.fields or name in self.files:
            raise MalformedForm(f"field {name!r} appears more than once", field=name)
        encoding = self.headers.get("content-transfer-encoding")
        if encoding is not None and encoding.strip().lower().decode(
                "latin-1") not in _IDENTITY_ENCODINGS:
            raise MalformedForm(f"field {name!r} uses an unsupported Content-Transfer-Encoding",
                                field=name)
        if name in self.file_fields:
            raw_filename = options.get(b"filename")
            self.filename = None if raw_filename is None else _clean_filename(raw_filename)
            content_type = self.headers.get("content-type")
            if content_type is not None:
                self.content_type = _decode(content_type).strip()[:255] or None
            self.temp, self.out = self.store.new_temp()
            self.temps.append(self.temp)
        elif b"filename" in options:
            raise MalformedForm(f"field {name!r} does not accept a file", field=name)
        else:
            self.value = bytearray()

    def on_part_data(self, data: bytes, start: int, end: int) -> None:
        n = end - start
        if self.out is not None:
            self.size += n
            if self.size > self.max_file_bytes:
                raise PayloadTooLarge(f"file {self.name!r} exceeds the limit of "
                                      f"{self.max_file_bytes} bytes",
                                      field=self.name, limit=self.max_file_bytes)
            chunk = memoryview(data)[start:end]
            self.digest.update(chunk)
            self.out.write(chunk)
        elif self.value is not None:
            self.fields_bytes += n
            if len(self.value) + n > self.limits.max_field_bytes:
                raise PayloadTooLarge(f"field {self.name!r} exceeds the limit of "
                                      f"{self.limits.max_field_bytes} bytes",
                                      field=self.name, limit=self.limits.max_field_bytes)
            if self.fields_bytes > self.limits.max_fields_bytes:
                raise PayloadTooLarge(f"form fields exceed the limit of "
                                      f"{self.limits.max_fields_bytes} bytes in total",
                                      field=self.name, limit=self.limits.max_fields_bytes)
            self.value += memoryview(data)[start:end]
        else:  # data before any headers_finished cannot happen; be strict anyway
            raise MalformedForm(f"part {self.parts} has data but no headers")

    def on_part_end(self) -> None:
        name = self.name
        if name is None:
            raise MalformedForm(f"part {self.parts} ended before its headers")
        if self.out is not None:
            self.out.close()
            assert self.temp is not None
            self.files[name] = UploadedFile(self.temp, self.digest.hexdigest(), self.size,
                                            self.filename, self.content_type)
            self.out = None
        else:
            assert self.value is not None
            try:
                self.fields[name] = self.value.decode("utf-8")
            except UnicodeDecodeError:
                raise MalformedForm(f"field {name!r} is not valid UTF-8", field=name) from None

    def on_end(self) -> None:
        self.done = True

    def close(self) -> None:
        if self.out is not None:
            self.out.close()
            self.out = None


async def _feed(stream: AsyncIterable[bytes], parser: MultipartParser, form: _FormBuilder,
                limits: FormLimits) -> None:
    received = 0
    async for chunk in stream:
        if not chunk:
            continue
        received += len(chunk)
        if received > limits.max_body_bytes:
            raise PayloadTooLarge(f"request body exceeds the limit of {limits.max_body_bytes} "
                                  f"bytes", limit=limits.max_body_bytes)
        try:
            parser.write(chunk)
        except FormParserError as exc:
            raise MalformedForm(f"malformed multipart body: {exc}") from None
        if form.done:
            return  # the epilogue, if any, is not read
        if form.parts == 0 and received > limits.max_preamble_bytes:
            raise MalformedForm(f"no multipart boundary within the first "
                                f"{limits.max_preamble_bytes} bytes")
    raise MalformedForm("multipart body ended before its closing boundary")


@contextlib.asynccontextmanager
async def parse_multipart(
    stream: AsyncIterable[bytes],
    content_type: str | None,
    *,
    store: ArtifactStore,
    file_fields: Collection[str] = (),
    limits: FormLimits | None = None,
    content_length: str | None = None,
) -> AsyncIterator[ParsedForm]:
    """Parse a multipart body from ``stream`` (an iterable of byte chunks).

    Parts named in ``file_fields`` are streamed to temp files in ``store.tmp_dir`` and
    hashed; every other part is a text field kept in memory. Temp files that are still
    in ``tmp/`` when the block exits (or when parsing fails) are deleted.
    """
    limits = limits or FormLimits()
    boundary = form_boundary(content_type)
    _check_content_length(content_length, limits.max_body_bytes)
    form = _FormBuilder(store, file_fields, limits)
    try:
        parser = MultipartParser(boundary, form.callbacks(),
                                 max_header_count=limits.max_header_count,
                                 max_header_size=limits.max_header_size)
        try:
            await _feed(stream, parser, form, limits)
        finally:
            form.close()
            aclose = getattr(stream, "aclose", None)
            if aclose is not None:
                await aclose()
        yield ParsedForm(dict(form.fields), dict(form.files))
    finally:
        form.close()
        for temp in form.temps:
            with contextlib.suppress(FileNotFoundError):
                temp.unlink()


def parse_form(
    request: Request,
    *,
    store: ArtifactStore,
    file_fields: Collection[str] = (),
    limits: FormLimits | None = None,
) -> contextlib.AbstractAsyncContextManager[ParsedForm]:
    """:func:`parse_multipart` over a Starlette/FastAPI request's body stream."""
    return parse_multipart(request.stream(), request.headers.get("content-type"),
                           store=store, file_fields=file_fields, limits=limits,
                           content_length=request.headers.get("content-length"))
