"""Readers for the recording tables of SPEC §2: CSV and NPZ, and the :class:`Table` and time
base helpers every reader shares (Parquet and ROS 2 bags live in :mod:`.parquet` and
:mod:`.rosbag`; :func:`.formats.read_table` dispatches to all of them by suffix).

Every reader returns a :class:`Table` (samples, channel names, sample rate, time of the
first sample) or raises :class:`~core.recordings.model.RecordingError` naming the file and
the row, column or field of the first problem. No other exception escapes for bad
*content* (bad arguments from the caller, e.g. a text-mode file object, are a TypeError).

Conventions
-----------
- ``row`` is the 1-based data row: the header is not counted, so data row ``r`` is line
  ``r + 1`` of the file. For NPZ, ``row`` is the 1-based sample number.
- Blank lines are refused except at the end of the file (trailing whitespace is ignored).
- Cells may carry spaces or tabs around the number and may be quoted; ``nan``/``inf`` are
  parsed and then refused as non-finite.
- The delimiter (``,``, ``;`` or tab) is the one the header row holds most of.
- Header names are stripped of surrounding whitespace. ``t`` (seconds) and ``timestamp``
  (milliseconds) are time columns, not channels; at most one of them may be present.
  A :class:`TimeSpec` may name another time column and the unit of its values.
- Sample rate: the time column must be strictly increasing and uniform: every period
  within :data:`RATE_TOLERANCE` (1 %) of the median period. Its rate is the mean rate
  ``(T-1)/(t_last-t_first)``, rounded to 12 significant digits so that recordings of one
  nominal rate get the identical float. A caller's ``sample_rate_hz`` must agree with the
  time column within the same tolerance and then wins (it is the declared, exact value).
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
import zipfile
from dataclasses import dataclass
from typing import IO, Any

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from .model import RecordingError, _check_unique_channels, check_expansion

#: Time columns of the CSV format and the factor from their unit to seconds.
TIME_COLUMNS: dict[str, float] = {"t": 1.0, "timestamp": 1e-3}
#: Units a ``time_unit`` may name and their factor to seconds.
TIME_UNITS: dict[str, float] = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
#: CSV delimiters that are detected from the header row.
DELIMITERS = (",", ";", "\t")
#: Relative tolerance of the uniform-rate check and of the rate agreement check.
RATE_TOLERANCE = 0.01
#: Largest uncompressed NPZ member read (guards against zip bombs).
MAX_NPZ_MEMBER_BYTES = 4 << 30

Source = str | os.PathLike | bytes | bytearray | memoryview | IO[bytes]

# What pyarrow's float64 conversion accepts (checked against pyarrow 26): ASCII decimal
# with optional sign, fraction and exponent, inf/infinity/nan in any case (nan with an
# optional payload), surrounded by spaces or tabs.
_NUMBER = re.compile(
    r"[ \t]*[+-]?(?:(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|inf|infinity"
    r"|nan(?:\([0-9A-Za-z_]*\))?)[ \t]*",
    re.IGNORECASE | re.ASCII,
)
_WHITESPACE = b" \t\r\n"
# A finite-looking, unquoted cell; a line of such cells needs no csv parsing in the slow
# pass, only a finiteness check when it could overflow (exponent or very long digits).
_PLAIN_CELL = r"[ \t]*[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?[ \t]*"
_RISKY = re.compile(r"[eE]|[0-9]{300}")


@dataclass(frozen=True)
class TimeSpec:
    """How to find a table's time base: the time ``column`` (default ``t`` in seconds or
    ``timestamp`` in milliseconds), its ``unit`` (one of :data:`TIME_UNITS`), and the
    ``fallback_rate_hz`` of a file that has no time column and no declared rate."""

    column: str | None = None
    unit: str | None = None
    fallback_rate_hz: float | None = None

    def __post_init__(self) -> None:
        if self.unit is not None and self.unit not in TIME_UNITS:
            raise RecordingError(
                f"time_unit must be one of {', '.join(TIME_UNITS)}, got {self.unit!r}",
                field="time_unit")
        if self.column is not None and (not isinstance(self.column, str)
                                        or not self.column.strip()):
            raise RecordingError(f"time_column must be a non-blank column name, got "
                                 f"{self.column!r}", field="time_column")


NO_TIME_SPEC = TimeSpec()


@dataclass(frozen=True, eq=False)
class Table:
    """Samples read from one file, before they become a :class:`Recording`.

    ``data`` is float64 T×C (read-only), ``channels`` its C names, ``sample_rate_hz`` the
    uniform rate and ``t0`` the time of the first sample in seconds (0 without a time
    column). Sample ``k`` is at time ``t0 + k / sample_rate_hz``.
    """

    data: np.ndarray
    channels: tuple[str, ...]
    sample_rate_hz: float
    t0: float = 0.0

    @property
    def n_samples(self) -> int:
        return int(self.data.shape[0])


# --------------------------------------------------------------------------- CSV


def read_csv(source: Source, *, file: str, sample_rate_hz: float | None = None,
             time: TimeSpec = NO_TIME_SPEC) -> Table:
    """Read a CSV recording: a header row, then one row of numbers per sample.

    The delimiter (``,``, ``;`` or tab) is the one the header row holds most of.

    ``source`` is a path, bytes or a binary file object. The fast path parses with
    pyarrow (multi-threaded, every column float64); when pyarrow refuses the file, a
    slow precise pass with the ``csv`` module finds the first bad row and column. A path
    is streamed to pyarrow block by block, never held in memory whole.
    """
    rate = check_sample_rate(sample_rate_hz, file=file)
    if isinstance(source, str | os.PathLike):
        try:
            handle = pa.OSFile(os.fspath(source), "r")
        except (OSError, pa.ArrowException) as exc:
            raise RecordingError(f"cannot be read: {exc}", file=file) from None
        with handle:
            return _read_csv(_FileView(handle, file), rate, file, time)
    return _read_csv(memoryview(_read_source(source, file)), rate, file, time)


def _read_csv(view: memoryview | _FileView, rate: float | None, file: str,
              time: TimeSpec) -> Table:
    end = _content_end(view)
    if end == 0:
        raise RecordingError("file is empty", file=file)
    header_end, body_start = _header_span(view, end)
    header = bytes(view[:header_end])
    delimiter = detect_delimiter(header)
    names = _parse_header(header, file, delimiter)
    time_col, channel_cols = _split_columns(names, file, time)
    if body_start >= end:
        raise RecordingError("no data rows: the file holds only the header", file=file)

    keys = [f"c{k}" for k in range(len(names))]
    try:
        if bytes(view[body_start : body_start + 3]) == b"\xef\xbb\xbf":
            raise ValueError("byte order mark inside the file")  # pyarrow would skip it
        body = (view.stream(body_start, end) if isinstance(view, _FileView)
                else pa.BufferReader(pa.py_buffer(view[body_start:end])))
        table = pacsv.read_csv(
            body,
            read_options=pacsv.ReadOptions(column_names=keys, use_threads=True),
            parse_options=pacsv.ParseOptions(delimiter=delimiter, ignore_empty_lines=False),
            convert_options=pacsv.ConvertOptions(
                column_types=dict.fromkeys(keys, pa.float64()),
                null_values=[],
                strings_can_be_null=False,
                quoted_strings_can_be_null=False,
            ),
        )
    except Exception as exc:  # any pyarrow failure: locate it precisely
        raise _locate_csv_problem(view, body_start, end, names, file, exc,
                                  delimiter) from None

    data, t = _arrow_arrays(table, channel_cols, time_col)
    del table
    return _finish_columns(data, t, names, channel_cols, time_col, rate, file, time)


def _arrow_arrays(table: Any, channel_cols: list[int],
                  time_col: int | None) -> tuple[np.ndarray, np.ndarray | None]:
    """The channel columns of a pyarrow table as one float64 T×C array, and its time column."""
    n = table.num_rows
    data = np.empty((n, len(channel_cols)), dtype=np.float64)
    for j, col in enumerate(channel_cols):
        _fill(data[:, j], table.column(col))
    t = None
    if time_col is not None:
        t = np.empty(n, dtype=np.float64)
        _fill(t, table.column(time_col))
    return data, t


def _finish_columns(data: np.ndarray, t: np.ndarray | None, names: list[str],
                    channel_cols: list[int], time_col: int | None, rate: float | None,
                    file: str, time: TimeSpec = NO_TIME_SPEC) -> Table:
    """Check the samples are finite and build the table (CSV and Parquet alike)."""
    _check_finite(data, [names[c] for c in channel_cols], t, time_col, names, file)
    channels = tuple(names[c] for c in channel_cols)
    return _columns_table(data, channels, t, None if t is None else names[time_col], rate,
                          file, time)


def _columns_table(
    data: np.ndarray,
    channels: tuple[str, ...],
    t: np.ndarray | None,
    time_name: str | None,
    rate: float | None,
    file: str,
    time: TimeSpec = NO_TIME_SPEC,
) -> Table:
    """The table of checked columns, its rate from the time column named ``time_name``
    (its unit ``time.unit``, else that of :data:`TIME_COLUMNS`) or, without one, from
    the caller's ``rate`` (else ``time.fallback_rate_hz``)."""
    if t is None:
        rate = rate if rate is not None else time.fallback_rate_hz
        if rate is None:
            raise RecordingError(
                "no time column ('t' or 'timestamp', or name one with time_column) and no "
                "sample_rate_hz given", file=file, field="sample_rate_hz",
            )
        return _table(data, channels, rate, 0.0)
    scale = TIME_UNITS[time.unit] if time.unit else TIME_COLUMNS.get(time_name, 1.0)
    rate, t0 = time_base(t, scale=scale, sample_rate_hz=rate, file=file, column=time_name)
    return _table(data, channels, rate, t0)


def _read_source(source: Source, file: str) -> pa.Buffer:
    if isinstance(source, bytes | bytearray | memoryview):
        return pa.py_buffer(source)
    if isinstance(source, str | os.PathLike):
        try:
            with pa.OSFile(os.fspath(source), "r") as f:
                return f.read_buffer()
        except (OSError, pa.ArrowException) as exc:
            raise RecordingError(f"cannot be read: {exc}", file=file) from None
    read = getattr(source, "read", None)
    if read is None:
        raise TypeError(f"source must be a path, bytes or a binary file object, not {source!r}")
    content = read()
    if not isinstance(content, bytes | bytearray | memoryview):
        raise TypeError("source must be opened in binary mode")
    return pa.py_buffer(content)


class _FileView:
    """Random access to an open file like a memoryview of its bytes: ``view[k]`` is an
    int, ``view[a:b]`` bytes (read on demand); ``stream(a, b)`` reads a range in order."""

    def __init__(self, handle: pa.NativeFile, file: str) -> None:
        self._handle, self._file = handle, file
        self._size = self._call(handle.size)

    def _call(self, fn, *args):
        try:
            return fn(*args)
        except (OSError, pa.ArrowException) as exc:
            raise RecordingError(f"cannot be read: {exc}", file=self._file) from None

    def __len__(self) -> int:
        return self._size

    def __getitem__(self, key: int | slice) -> int | bytes:
        if isinstance(key, slice):
            start, stop, step = key.indices(self._size)
            if step != 1:
                raise ValueError("only contiguous slices are supported")
            return self._call(self._handle.read_at, max(0, stop - start), start)
        k = key + self._size if key < 0 else key
        if not 0 <= k < self._size:
            raise IndexError(key)
        return self._call(self._handle.read_at, 1, k)[0]

    def stream(self, start: int, stop: int) -> _FileRange:
        return _FileRange(self._handle, start, stop)


class _FileRange:
    """Bytes ``start:stop`` of an open file as a readable binary stream (for pyarrow)."""

    closed = False

    def __init__(self, handle: pa.NativeFile, start: int, stop: int) -> None:
        self._handle, self._pos, self._stop = handle, start, stop

    def read(self, n: int | None = -1) -> bytes:
        left = self._stop - self._pos
        n = left if n is None or n < 0 else min(n, left)
        data = self._handle.read_at(n, self._pos) if n > 0 else b""
        self._pos += len(data)
        return data


def _content_end(view: memoryview | _FileView) -> int:
    """Length of ``view`` without trailing whitespace (scanned from the end, chunk-wise)."""
    end = len(view)
    while end > 0:
        start = max(0, end - 4096)
        chunk = bytes(view[start:end]).rstrip(_WHITESPACE)
        if chunk:
            return start + len(chunk)
        end = start
    return 0


def _header_span(view: memoryview | _FileView, end: int) -> tuple[int, int]:
    """(end of the header line, start of the body); the header is the first physical line."""
    pos = 0
    while pos < end:
        chunk = bytes(view[pos : min(end, pos + 65536)])
        m = re.search(rb"[\r\n]", chunk)
        if m:
            header_end = pos + m.start()
            nxt = header_end + 1
            if view[header_end] == 0x0D and nxt < end and view[nxt] == 0x0A:
                nxt += 1
            return header_end, nxt
        pos += len(chunk)
    return end, end


def detect_delimiter(header: bytes) -> str:
    """The delimiter of a CSV header row: the one of :data:`DELIMITERS` it holds most of
    outside quotes (``,`` when it holds none, i.e. a single column)."""
    counts = dict.fromkeys(DELIMITERS, 0)
    quoted = False
    for ch in header.decode("utf-8", errors="replace"):
        if ch == '"':
            quoted = not quoted
        elif not quoted and ch in counts:
            counts[ch] += 1
    best = max(DELIMITERS, key=lambda d: counts[d])  # ties: the earlier of , ; tab
    return best if counts[best] else ","


def _parse_header(raw: bytes, file: str, delimiter: str = ",") -> list[str]:
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RecordingError(
            f"header is not UTF-8 text (bad byte at offset {exc.start})", file=file
        ) from None
    try:
        rows = list(csv.reader([text], strict=True, delimiter=delimiter))
    except csv.Error as exc:
        raise RecordingError(f"header row cannot be parsed: {exc}", file=file) from None
    if not rows or not rows[0]:
        raise RecordingError("header row is empty", file=file)
    names = [name.strip() for name in rows[0]]
    for k, name in enumerate(names):
        if not name:
            raise RecordingError(f"header column {k + 1} has a blank name", file=file,
                                 column=f"#{k + 1}")
    if all(_NUMBER.fullmatch(name) for name in names):
        raise RecordingError(
            "the first row is numeric: a header row with column names is required", file=file
        )
    _check_unique_channels(names, file)
    return names


def _split_columns(names: list[str], file: str,
                   time: TimeSpec = NO_TIME_SPEC) -> tuple[int | None, list[int]]:
    if time.column is not None:
        wanted = time.column.strip()
        if wanted not in names:
            raise RecordingError(
                f"time_column {wanted!r} is not a column; the file's columns are "
                f"{', '.join(map(repr, names))}", file=file, field="time_column")
        time_col = names.index(wanted)
        channel_cols = [k for k in range(len(names)) if k != time_col]
        if not channel_cols:
            raise RecordingError("no channel columns (only a time column)", file=file)
        return time_col, channel_cols
    time_cols = [k for k, name in enumerate(names) if name in TIME_COLUMNS]
    if len(time_cols) > 1:
        raise RecordingError(
            "both 't' and 'timestamp' present: give one time column",
            file=file,
            column=names[time_cols[1]],
        )
    channel_cols = [k for k, name in enumerate(names) if name not in TIME_COLUMNS]
    if not channel_cols:
        raise RecordingError("no channel columns (only a time column)", file=file)
    return (time_cols[0] if time_cols else None), channel_cols


def _fill(out: np.ndarray, column: pa.ChunkedArray) -> None:
    pos = 0
    for chunk in column.chunks:
        values = chunk.to_numpy(zero_copy_only=False)
        out[pos : pos + len(values)] = values
        pos += len(values)


def _locate_csv_problem(
    view: memoryview | _FileView, body_start: int, end: int, names: list[str], file: str,
    exc: Exception, delimiter: str = ",",
) -> RecordingError:
    """The slow precise pass: the first problem of the body, with its row and column.

    Reads physical lines (so data row ``r`` is line ``r + 1``); undecodable bytes are kept
    as U+DC80..U+DCFF (surrogateescape) so that the first problem in file order is
    reported, whatever its kind. Plain rows are recognised by one regex per line.
    """
    ncols = len(names)
    sep = re.escape(delimiter)
    plain = re.compile(rf"{_PLAIN_CELL}(?:{sep}{_PLAIN_CELL}){{{ncols - 1}}}", re.ASCII)
    lines = io.TextIOWrapper(
        io.BytesIO(bytes(view[body_start:end])),
        encoding="utf-8",
        errors="surrogateescape",
        newline="",
    )
    for row, line in enumerate(lines, start=1):
        line = line.rstrip("\r\n")
        if plain.fullmatch(line) and (
            not _RISKY.search(line)
            or all(map(math.isfinite, map(float, line.split(delimiter))))
        ):
            continue
        problem = _row_problem(line, row, names, file, delimiter)
        if problem is not None:
            return problem
    return RecordingError(f"cannot be parsed as CSV: {_shorten(str(exc), 200)}", file=file)


def _row_problem(line: str, row: int, names: list[str], file: str,
                 delimiter: str = ",") -> RecordingError | None:
    if not line:
        return RecordingError("blank line", file=file, row=row)
    try:
        cells = next(csv.reader([line], delimiter=delimiter))
    except csv.Error as err:
        return RecordingError(f"malformed CSV: {err}", file=file, row=row)
    if len(cells) != len(names):
        shown = "tab" if delimiter == "\t" else repr(delimiter)
        return RecordingError(
            f"found {len(cells)} fields separated by {shown}, the header has {len(names)} "
            f"({', '.join(map(repr, names))}); every row needs one value per column",
            file=file, row=row,
        )
    for name, cell in zip(names, cells, strict=True):
        if _NUMBER.fullmatch(cell) is None:
            undecodable = [ch for ch in cell if "\udc80" <= ch <= "\udcff"]
            if undecodable:
                problem = f"not UTF-8 text (bad byte 0x{ord(undecodable[0]) - 0xDC00:02x})"
            elif not cell.strip(" \t"):
                problem = "empty cell"
            else:
                problem = f"not a number: {_shorten(cell)!r}"
            return RecordingError(problem, file=file, row=row, column=name)
        if not _finite_cell(cell):
            return RecordingError(
                f"non-finite value {cell.strip()!r}", file=file, row=row, column=name
            )
    return None


def _finite_cell(cell: str) -> bool:
    s = cell.strip(" \t").lower().lstrip("+-")
    if s.startswith(("inf", "nan")):
        return False
    return math.isfinite(float(cell))


def _shorten(text: str, n: int = 40) -> str:
    return text if len(text) <= n else text[: n - 1] + "…"


def _describe(exc: BaseException) -> str:
    """A library's exception as a short message (its type when it carries none)."""
    return _shorten(str(exc) or type(exc).__name__, 200)


# --------------------------------------------------------------------------- NPZ


def read_npz(source: Source, *, file: str, sample_rate_hz: float | None = None) -> Table:
    """Read an NPZ recording: ``data`` (T×C, numeric), optional ``channels`` and ``t``.

    ``channels`` is a 1-D string array of C names (default ``ch0 … ch{C-1}``), ``t`` a
    1-D numeric array of T times in seconds. Pickles and object arrays are refused
    (``allow_pickle=False``); other members are ignored. Errors about a member name it
    in ``field`` (``data``, ``channels``, ``t``).
    """
    rate = check_sample_rate(sample_rate_hz, file=file)
    if isinstance(source, bytes | bytearray | memoryview):
        source = io.BytesIO(bytes(source))
    elif not isinstance(source, str | os.PathLike) and not hasattr(source, "read"):
        raise TypeError(f"source must be a path, bytes or a binary file object, not {source!r}")
    magic = _magic(source)
    if magic is not None and not magic.startswith(b"PK"):
        if magic.startswith(b"\x80") or magic.startswith(b"\x93NUMPY"):
            problem = "a pickle or a single .npy array, not an NPZ archive; use numpy.savez"
        else:
            problem = "not an NPZ archive (no zip signature); use numpy.savez"
        raise RecordingError(problem, file=file)
    try:
        archive = np.load(source, allow_pickle=False)
    except Exception as exc:
        raise RecordingError(f"not a readable NPZ archive: {_shorten(str(exc), 200)}",
                             file=file) from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise RecordingError("not an NPZ archive (a single .npy array?); use numpy.savez",
                             file=file)
    with archive:
        members = set(archive.files)
        if "data" not in members:
            raise RecordingError("the archive has no 'data' array", file=file, field="data")
        data = _npz_member(archive, "data", file)
        names = _npz_member(archive, "channels", file) if "channels" in members else None
        t = _npz_member(archive, "t", file) if "t" in members else None

    _require_numeric(data, "data", file)
    if data.ndim != 2:
        raise RecordingError(f"data must be 2-D T×C, got shape {data.shape}", file=file,
                             field="data")
    if data.shape[0] == 0:
        raise RecordingError("data holds no samples", file=file, field="data")
    if data.shape[1] == 0:
        raise RecordingError("data holds no channels", file=file, field="data")
    data = np.ascontiguousarray(data, dtype=np.float64)
    n, c = data.shape

    if names is None:
        channels = tuple(f"ch{k}" for k in range(c))
    else:
        channels = _npz_channels(names, c, file)
    if t is not None:
        if t.ndim != 1 or t.shape[0] != n:
            raise RecordingError(f"t must be 1-D with {n} times, got shape {t.shape}",
                                 file=file, field="t")
        _require_numeric(t, "t", file)
        t = t.astype(np.float64)
    _check_finite(data, list(channels), t, None, None, file)
    if t is None:
        if rate is None:
            raise RecordingError("no 't' array and no sample_rate_hz given", file=file,
                                 field="sample_rate_hz")
        return _table(data, channels, rate, 0.0)
    rate, t0 = time_base(t, scale=1.0, sample_rate_hz=rate, file=file, field="t")
    return _table(data, channels, rate, t0)


def _magic(source: Any) -> bytes | None:
    """The first bytes of ``source`` (restoring a file object's position), None if unknown."""
    try:
        if isinstance(source, str | os.PathLike):
            with open(source, "rb") as f:
                return f.read(8)
        position = source.tell()
        head = source.read(8)
        source.seek(position)
        return head if isinstance(head, bytes) else None
    except (OSError, AttributeError, ValueError):
        return None


def _npz_member(archive: Any, key: str, file: str) -> np.ndarray:
    try:
        member = f"{key}.npy" if f"{key}.npy" in archive.zip.namelist() else key
        info = archive.zip.getinfo(member)
        if info.file_size > MAX_NPZ_MEMBER_BYTES:
            raise RecordingError(
                f"{member} is {info.file_size} bytes uncompressed, above the limit of "
                f"{MAX_NPZ_MEMBER_BYTES}", file=file, field=key,
            )
        check_expansion(info.file_size, info.compress_size, member, file)
        value = archive[key]
    except RecordingError:
        raise
    except (KeyError, zipfile.BadZipFile) as exc:
        raise RecordingError(f"{key!r} cannot be read: {exc}", file=file, field=key) from None
    except Exception as exc:  # ValueError for object arrays, zlib/EOF errors, MemoryError
        raise RecordingError(f"{key!r} cannot be read: {_shorten(str(exc), 200)}", file=file,
                             field=key) from None
    if not isinstance(value, np.ndarray):
        raise RecordingError(f"{key!r} is not a .npy array", file=file, field=key)
    return value


def _require_numeric(array: np.ndarray, key: str, file: str) -> None:
    if array.dtype.kind not in "iuf":
        raise RecordingError(f"{key} must be numeric (int or float), got dtype {array.dtype}",
                             file=file, field=key)


def _npz_channels(names: np.ndarray, c: int, file: str) -> tuple[str, ...]:
    if names.ndim != 1 or names.shape[0] != c:
        raise RecordingError(f"channels must be 1-D with {c} names, got shape {names.shape}",
                             file=file, field="channels")
    if names.dtype.kind == "U":
        channels = [str(name) for name in names]
    elif names.dtype.kind == "S":
        try:
            channels = [bytes(name).decode("utf-8") for name in names]
        except UnicodeDecodeError:
            raise RecordingError("channel names are not UTF-8", file=file,
                                 field="channels") from None
    else:
        raise RecordingError(f"channels must be a string array, got dtype {names.dtype}",
                             file=file, field="channels")
    for k, name in enumerate(channels):
        if not name.strip():
            raise RecordingError(f"channel {k + 1} has a blank name", file=file,
                                 field="channels", column=f"#{k + 1}")
    _check_unique_channels(channels, file)
    return tuple(channels)


# --------------------------------------------------------------------------- shared


def check_sample_rate(value: object, *, file: str | None = None,
                      field: str = "sample_rate_hz") -> float | None:
    """``value`` as a positive finite float (None stays None), else RecordingError."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise RecordingError(f"sample_rate_hz must be a number, got {_shorten(repr(value))}",
                             file=file, field=field)
    try:
        rate = float(value)
    except OverflowError:
        rate = math.inf
    if not math.isfinite(rate) or rate <= 0:
        raise RecordingError(f"sample_rate_hz must be positive and finite, got {value!r}",
                             file=file, field=field)
    return rate


def time_base(
    t: np.ndarray,
    *,
    scale: float,
    sample_rate_hz: float | None,
    file: str,
    column: str | None = None,
    field: str | None = None,
    what: str | None = None,
) -> tuple[float, float]:
    """(sample rate in Hz, t0 in seconds) from a time vector in units of ``scale`` seconds.

    Checks that time strictly increases and that every period lies within
    :data:`RATE_TOLERANCE` of the median; the offending sample is reported as ``row``.
    ``what`` names the times in the rate-disagreement message (default: the time column
    or array).
    """
    where = {"file": file, "column": column, "field": field}
    n = t.shape[0]
    t0 = float(t[0]) * scale
    if n < 2:
        if sample_rate_hz is None:
            raise RecordingError("a single sample: give sample_rate_hz", file=file,
                                 field="sample_rate_hz")
        return sample_rate_hz, t0
    with np.errstate(all="ignore"):
        d = np.diff(t)
        bad = np.flatnonzero(~(d > 0))
        if bad.size:
            i = int(bad[0])
            raise RecordingError(
                f"time does not strictly increase ({float(t[i + 1])!r} after {float(t[i])!r})",
                row=i + 2, **where,
            )
        med, off = irregular_periods(d)
        if off.size:
            i = int(off[0])
            raise RecordingError(
                f"non-uniform sampling: period {d[i] * scale:.6g} s differs from the median "
                f"{med * scale:.6g} s by more than {RATE_TOLERANCE:.0%}",
                row=i + 2, **where,
            )
        span = float(t[-1] - t[0]) * scale
        estimate = nominal_rate(n - 1, span)
    if not (math.isfinite(estimate) and estimate > 0):
        raise RecordingError(f"time column gives no usable sample rate ({estimate} Hz)", **where)
    what = what or f"time {'column ' + repr(column) if column else 'array'}"
    return agreed_rate(estimate, sample_rate_hz, file=file, what=what), t0


def irregular_periods(d: np.ndarray, tolerance: float = RATE_TOLERANCE) -> tuple[float, np.ndarray]:
    """(median period, indices of the periods of ``d`` off it by more than ``tolerance``).

    NaN periods count as off. This is the uniform-rate test of :func:`time_base`.
    """
    with np.errstate(all="ignore"):
        med = float(np.median(d))
        return med, np.flatnonzero(~(np.abs(d - med) <= tolerance * med))


def nominal_rate(periods: float, span: float) -> float:
    """``periods / span`` Hz rounded to 12 significant digits (inf for a span <= 0), so that
    recordings of one nominal rate get the identical float."""
    return float(f"{periods / span:.12g}") if span > 0 else math.inf


def agreed_rate(estimate: float, sample_rate_hz: float | None, *, file: str, what: str) -> float:
    """The caller's ``sample_rate_hz`` if it agrees with ``estimate`` (the rate of ``what``,
    e.g. "time column 't'") within :data:`RATE_TOLERANCE`, ``estimate`` without one."""
    if sample_rate_hz is None:
        return estimate
    if abs(estimate - sample_rate_hz) > RATE_TOLERANCE * sample_rate_hz:
        raise RecordingError(
            f"sample_rate_hz {sample_rate_hz:g} disagrees with the {estimate:.6g} Hz of the "
            f"{what}",
            file=file, field="sample_rate_hz",
        )
    return sample_rate_hz


def _check_finite(
    data: np.ndarray,
    channels: list[str],
    t: np.ndarray | None,
    time_col: int | None,
    names: list[str] | None,
    file: str,
) -> None:
    """Refuse NaN/Inf; report the first in file order (row, then column)."""
    first: tuple[int, int, str, float, bool] | None = None  # row, file column, name, value, is_t
    if not np.isfinite(data).all():
        r, c = (int(x) for x in np.argwhere(~np.isfinite(data))[0])
        pos = names.index(channels[c]) if names is not None else c
        first = (r, pos, channels[c], float(data[r, c]), False)
    if t is not None and not np.isfinite(t).all():
        r = int(np.flatnonzero(~np.isfinite(t))[0])
        pos = time_col if time_col is not None else -1
        if first is None or (r, pos) < first[:2]:
            first = (r, pos, names[time_col] if names is not None else "t", float(t[r]), True)
    if first is None:
        return
    r, _, name, value, is_t = first
    if is_t and names is None:
        raise RecordingError(f"non-finite time {value}", file=file, row=r + 1, field="t")
    raise RecordingError(f"non-finite value {value}", file=file, row=r + 1, column=name)


def _table(data: np.ndarray, channels: tuple[str, ...], rate: float, t0: float) -> Table:
    data.setflags(write=False)
    return Table(data=data, channels=channels, sample_rate_hz=float(rate), t0=float(t0))
