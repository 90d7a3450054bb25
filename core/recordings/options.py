"""How to read a file that another tool wrote (SPEC §2): time column and unit, channel
mapping, resampling to the dataset's rate.

The same options come from a labels.json entry (JSON values) or an upload's form fields
(already decoded from text by the caller), and :func:`read_options` checks both.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from fractions import Fraction

import numpy as np

from .labels import kind, short
from .model import Event, RecordingError
from .readers import RATE_TOLERANCE, TIME_UNITS, Table, TimeSpec

#: The option keys (of a labels.json entry and of the upload form).
OPTION_KEYS = frozenset({"time_column", "time_unit", "channel_map", "resample"})
#: Largest up or down factor of a resampling (beyond it the rates are not a simple ratio).
MAX_RESAMPLE_FACTOR = 1000


@dataclass(frozen=True)
class ReadOptions:
    """``time_column``/``time_unit`` locate the time base, ``channel_map`` (file column →
    dataset channel, in the dataset's order) selects, renames and reorders channels,
    ``resample`` allows a file at another rate to be resampled to the dataset's."""

    time_column: str | None = None
    time_unit: str | None = None
    channel_map: tuple[tuple[str, str], ...] | None = None
    resample: bool = False

    def time_spec(self, fallback_rate_hz: float | None) -> TimeSpec:
        return TimeSpec(self.time_column, self.time_unit, fallback_rate_hz)


DEFAULT_OPTIONS = ReadOptions()


def read_options(values: Mapping, *, file: str | None, where: str = "") -> ReadOptions:
    """The options among ``values`` (a labels.json entry or decoded form fields)."""
    column = values.get("time_column")
    if column is not None and (not isinstance(column, str) or not column.strip()):
        raise RecordingError(f"time_column must be a column name, got {short(column)}",
                             file=file, field=f"{where}time_column")
    unit = values.get("time_unit")
    if unit is not None and unit not in TIME_UNITS:
        raise RecordingError(f"time_unit must be one of {', '.join(TIME_UNITS)}, got "
                             f"{short(unit)}", file=file, field=f"{where}time_unit")
    resample = values.get("resample", False)
    if resample is None:
        resample = False
    if not isinstance(resample, bool):
        raise RecordingError(f"resample must be true or false, got {short(resample)}",
                             file=file, field=f"{where}resample")
    mapping = values.get("channel_map")
    return ReadOptions(column.strip() if column else None, unit,
                       None if mapping is None else _channel_map(mapping, file, where),
                       resample)


def _channel_map(mapping: object, file: str | None, where: str) -> tuple[tuple[str, str], ...]:
    field = f"{where}channel_map"
    if not isinstance(mapping, Mapping) or not mapping:
        raise RecordingError(
            f"channel_map must be a non-empty JSON object (file column → dataset channel), "
            f"got {kind(mapping)}", file=file, field=field)
    pairs = []
    for source, target in mapping.items():
        if not isinstance(target, str) or not target.strip():
            raise RecordingError(f"channel_map maps {source!r} to {short(target)}; a "
                                 "channel name (non-blank string) is expected", file=file,
                                 field=f"{field}.{source}")
        pairs.append((str(source).strip(), target.strip()))
    targets = [t for _, t in pairs]
    for t in targets:
        if targets.count(t) > 1:
            raise RecordingError(f"channel_map maps two columns to {t!r}", file=file,
                                 field=field)
    return tuple(pairs)


def apply_channel_map(table: Table, channel_map: tuple[tuple[str, str], ...] | None,
                      file: str) -> Table:
    """The table's columns selected, renamed and ordered by ``channel_map``."""
    if channel_map is None:
        return table
    missing = [source for source, _ in channel_map if source not in table.channels]
    if missing:
        raise RecordingError(
            f"channel_map names column {missing[0]!r}, which the file does not have; its "
            f"channel columns are {', '.join(map(repr, table.channels))}", file=file,
            field="channel_map")
    columns = [table.channels.index(source) for source, _ in channel_map]
    data = np.ascontiguousarray(table.data[:, columns])
    data.setflags(write=False)
    return replace(table, data=data, channels=tuple(target for _, target in channel_map))


def conform_rate(table: Table, events: tuple[Event, ...], target_hz: float | None,
                 resample: bool, file: str) -> tuple[Table, tuple[Event, ...]]:
    """The table at the dataset's rate ``target_hz``: unchanged within
    :data:`RATE_TOLERANCE` (the declared rate wins), polyphase-resampled when ``resample``
    (``scipy.signal.resample_poly``; event ``i`` moves to the nearest new sample
    ``i * up / down``), else an error naming both rates and the option."""
    rate = table.sample_rate_hz
    if target_hz is None or abs(rate - target_hz) <= RATE_TOLERANCE * target_hz:
        return (table if target_hz is None else replace(table, sample_rate_hz=target_hz),
                events)
    if not resample:
        raise RecordingError(
            f"the file is sampled at {rate:g} Hz but the dataset at {target_hz:g} Hz; send "
            f"resample=true to resample it to {target_hz:g} Hz, or upload it to a dataset "
            f"at {rate:g} Hz", file=file, field="resample")
    ratio = (Fraction(target_hz).limit_denominator(MAX_RESAMPLE_FACTOR)
             / Fraction(rate).limit_denominator(MAX_RESAMPLE_FACTOR))
    up, down = ratio.numerator, ratio.denominator
    if max(up, down) > MAX_RESAMPLE_FACTOR:
        raise RecordingError(
            f"cannot resample {rate:g} Hz to {target_hz:g} Hz: the ratio {up}/{down} is not "
            f"a simple fraction (factors up to {MAX_RESAMPLE_FACTOR})", file=file,
            field="resample")
    from scipy.signal import resample_poly

    data = np.ascontiguousarray(resample_poly(table.data, up, down, axis=0))
    data.setflags(write=False)
    n = data.shape[0]
    moved = tuple(Event(e.label, min(n - 1, math.floor(e.index * up / down + 0.5)),
                        e.attributes) for e in events)
    return replace(table, data=data, sample_rate_hz=float(target_hz)), moved
