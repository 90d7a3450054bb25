"""The Parquet reader of SPEC §2: the CSV conventions on a Parquet table.

Column names are stripped of surrounding whitespace; ``t`` (seconds) or ``timestamp``
(milliseconds) is the optional time column, every other column a channel. Columns must be
integers or floats (any width); booleans, strings, decimals, temporal, nested and
dictionary-encoded columns are refused naming the column. Nulls and NaN/Inf are refused
naming the (1-based) row and the column; the first problem in file order (row, then
column) is reported. A file pyarrow cannot parse is a :class:`RecordingError`, never a
pyarrow exception.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from .model import RecordingError, _check_unique_channels, check_expansion
from .readers import (
    NO_TIME_SPEC,
    Source,
    Table,
    TimeSpec,
    _arrow_arrays,
    _describe,
    _finish_columns,
    _read_source,
    _split_columns,
    check_sample_rate,
)

#: Largest table read, as float64 cells × 8 bytes (guards against decompression bombs).
MAX_PARQUET_BYTES = 4 << 30


def read_parquet(source: Source, *, file: str, sample_rate_hz: float | None = None,
                 time: TimeSpec = NO_TIME_SPEC) -> Table:
    """Read a Parquet recording: one numeric column per channel, optional ``t``/``timestamp``.

    ``source`` is a path, bytes or a binary file object. ``row`` in errors is the 1-based
    row of the table.
    """
    rate = check_sample_rate(sample_rate_hz, file=file)
    buf = _read_source(source, file)
    if buf.size == 0:
        raise RecordingError("file is empty", file=file)
    try:
        parquet = pq.ParquetFile(pa.BufferReader(buf))
        schema = parquet.schema_arrow
        n_rows = parquet.metadata.num_rows
    except Exception as exc:  # ArrowInvalid, OSError, ...: not Parquet, truncated, corrupt
        raise RecordingError(f"not a readable Parquet file: {_describe(exc)}",
                             file=file) from None

    names = [str(name).strip() for name in schema.names]
    if not names:
        raise RecordingError("the table has no columns", file=file)
    for k, name in enumerate(names):
        if not name:
            raise RecordingError(f"column {k + 1} has a blank name", file=file,
                                 column=f"#{k + 1}")
    _check_unique_channels(names, file)
    time_col, channel_cols = _split_columns(names, file, time)
    for name, column_type in zip(names, schema.types, strict=True):
        problem = _type_problem(column_type)
        if problem is not None:
            raise RecordingError(problem, file=file, column=name)
    if n_rows == 0:
        raise RecordingError("no data rows: the table is empty", file=file)
    if n_rows * len(names) * 8 > MAX_PARQUET_BYTES:
        raise RecordingError(
            f"{n_rows} rows × {len(names)} columns exceed the limit of "
            f"{MAX_PARQUET_BYTES} bytes of samples", file=file,
        )
    check_expansion(n_rows * len(names) * 8, buf.size, "the table", file)

    try:
        table = parquet.read(use_threads=True)
    except Exception as exc:  # corrupt pages, bad compression, ...
        raise RecordingError(f"cannot be read as Parquet: {_describe(exc)}",
                             file=file) from None
    if table.num_rows == 0:
        raise RecordingError("no data rows: the table is empty", file=file)
    _check_nulls(table, names, file)

    data, t = _arrow_arrays(table, channel_cols, time_col)
    del table
    return _finish_columns(data, t, names, channel_cols, time_col, rate, file, time)


def _type_problem(column_type: pa.DataType) -> str | None:
    if pa.types.is_integer(column_type) or pa.types.is_floating(column_type):
        return None
    if pa.types.is_dictionary(column_type):
        kind = f"a dictionary-encoded (categorical) column of {column_type.value_type}"
    elif pa.types.is_null(column_type):
        kind = "a column without values (type null)"
    else:
        kind = f"a column of type {column_type}"
    return f"{kind}: channels and time must be ints or floats"


def _check_nulls(table: pa.Table, names: list[str], file: str) -> None:
    """Refuse nulls; report the first in file order (row, then column)."""
    first: tuple[int, int] | None = None
    for k in range(table.num_columns):
        column = table.column(k)
        if column.null_count == 0:
            continue
        row = int(np.flatnonzero(pc.is_null(column).to_numpy(zero_copy_only=False))[0])
        if first is None or (row, k) < first:
            first = (row, k)
    if first is not None:
        row, k = first
        raise RecordingError("missing value (null)", file=file, row=row + 1, column=names[k])

