"""The data model of SPEC §2: events, recordings, datasets, and the one loader error."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: How far a compressed recording may expand: beyond ``MAX_EXPANSION`` × its stored size
#: (and beyond ``EXPANSION_FLOOR_BYTES``, below which any ratio is fine), it is refused
#: before it is decoded. Sensor data compresses by a few times; bombs by thousands.
MAX_EXPANSION = 200
EXPANSION_FLOOR_BYTES = 64 << 20


def check_expansion(decoded: int, stored: int, what: str, file: str) -> None:
    """RecordingError if ``decoded`` bytes from ``stored`` ones look like a decompression bomb."""
    if decoded > EXPANSION_FLOOR_BYTES and decoded > MAX_EXPANSION * max(stored, 1):
        raise RecordingError(
            f"{what} expands from {stored} to {decoded} bytes (over {MAX_EXPANSION}×); "
            "refused as a decompression bomb", file=file)


class RecordingError(ValueError):
    """Malformed recording input. The message names the file and the row, column or field.

    The location is also kept in attributes so that callers (the HTTP layer, tests) can
    report it structurally: ``file``, ``row`` (1-based data row, header excluded),
    ``column`` (channel or column name) and ``field`` (a labels.json path such as
    ``[3].events[0].index``).
    """

    def __init__(
        self,
        problem: str,
        *,
        file: str | None = None,
        row: int | None = None,
        column: str | None = None,
        field: str | None = None,
    ) -> None:
        self.problem = problem
        self.file = file
        self.row = row
        self.column = column
        self.field = field
        super().__init__(self._compose())

    def _compose(self) -> str:
        where = []
        if self.file is not None:
            where.append(self.file)
        if self.field is not None:
            where.append(f"field {self.field}")
        if self.row is not None:
            where.append(f"row {self.row}")
        if self.column is not None:
            where.append(f"column {self.column!r}")
        return f"{', '.join(where)}: {self.problem}" if where else self.problem

    def __reduce__(self):
        # Keep the location across pickling (worker processes, Celery results).
        return (_rebuild_error, (self.problem, self.file, self.row, self.column, self.field))

    def located(self, **where: str | int | None) -> RecordingError:
        """The same problem with missing location parts filled in (existing ones kept)."""
        merged = {
            key: getattr(self, key) if getattr(self, key) is not None else where.get(key)
            for key in ("file", "row", "column", "field")
        }
        return RecordingError(self.problem, **merged)


def _rebuild_error(problem, file, row, column, field) -> RecordingError:
    return RecordingError(problem, file=file, row=row, column=column, field=field)


@dataclass(frozen=True)
class Event:
    """A labelled transient at a sample index (SPEC §2), with the attributes (JSON scalars)
    its source gave beyond label and position."""

    label: str
    index: int
    attributes: Mapping[str, Any] = field(default_factory=dict, hash=False)


@dataclass(frozen=True, eq=False)
class Recording:
    """A T×C array at a uniform rate with channel names, a group, events and the
    recording's attributes (JSON scalars its labels gave beyond the format's keys; SPEC §2).

    ``data`` is stored as a read-only, C-contiguous float64 array. Construction validates
    the invariants every later stage relies on and raises :class:`RecordingError`.
    """

    name: str
    data: np.ndarray
    channels: tuple[str, ...]
    sample_rate_hz: float
    group: str
    events: tuple[Event, ...] = field(default=())
    attributes: Mapping[str, Any] = field(default_factory=dict)
    #: time of the first sample on the file's own clock, in seconds (0 without a time column)
    t0: float = 0.0

    def __post_init__(self) -> None:
        data = np.ascontiguousarray(self.data, dtype=np.float64)
        if data is self.data:
            data = data.view()  # make a read-only view, not the caller's array read-only
        if data.ndim != 2:
            raise RecordingError(f"data must be T×C, got shape {data.shape}", file=self.name)
        if data.shape[0] == 0 or data.shape[1] == 0:
            raise RecordingError("recording is empty", file=self.name)
        channels = tuple(str(c) for c in self.channels)
        if len(channels) != data.shape[1]:
            raise RecordingError(
                f"{len(channels)} channel names for {data.shape[1]} columns", file=self.name
            )
        _check_unique_channels(channels, self.name)
        bad = ~np.isfinite(data)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            raise RecordingError(
                f"non-finite value {data[row, col]}",
                file=self.name,
                row=int(row) + 1,
                column=channels[col],
            )
        rate = float(self.sample_rate_hz)
        if not np.isfinite(rate) or rate <= 0:
            raise RecordingError(f"sample rate must be positive, got {self.sample_rate_hz}",
                                 file=self.name, field="sample_rate_hz")
        events = tuple(self.events)
        for k, event in enumerate(events):
            if not isinstance(event, Event) or isinstance(event.index, bool) or not isinstance(
                event.index, int | np.integer
            ):
                raise RecordingError(f"event {event!r} is not an Event with an integer index",
                                     file=self.name, field=f"events[{k}]")
            if not 0 <= event.index < data.shape[0]:
                raise RecordingError(
                    f"event index {event.index} out of range 0..{data.shape[0] - 1}",
                    file=self.name,
                    field=f"events[{k}].index",
                )
        data.setflags(write=False)
        object.__setattr__(self, "data", data)
        object.__setattr__(self, "channels", channels)
        object.__setattr__(self, "sample_rate_hz", rate)
        object.__setattr__(self, "group", str(self.group))
        object.__setattr__(self, "attributes", dict(self.attributes))
        object.__setattr__(self, "t0", float(self.t0))
        events = (Event(e.label, int(e.index), dict(e.attributes)) for e in events)
        object.__setattr__(self, "events", tuple(sorted(events, key=lambda e: (e.index, e.label))))

    @property
    def n_samples(self) -> int:
        return int(self.data.shape[0])

    @property
    def n_channels(self) -> int:
        return int(self.data.shape[1])

    @property
    def labels(self) -> frozenset[str]:
        return frozenset(e.label for e in self.events)

    def event_indices(self, label: str) -> np.ndarray:
        """Sorted sample indices of the events of ``label`` (int64)."""
        return np.array([e.index for e in self.events if e.label == label], dtype=np.int64)


def _check_unique_channels(channels: Sequence[str], file: str | None) -> None:
    seen: set[str] = set()
    for name in channels:
        if name in seen:
            raise RecordingError(f"duplicate channel name {name!r}", file=file, column=name)
        seen.add(name)


@dataclass(frozen=True, eq=False)
class Dataset:
    """A named set of recordings that share channels and sample rate (SPEC §2)."""

    recordings: tuple[Recording, ...]
    name: str = "dataset"

    def __post_init__(self) -> None:
        recordings = tuple(self.recordings)
        if not recordings:
            raise RecordingError("dataset holds no recordings")
        first = recordings[0]
        for rec in recordings[1:]:
            if rec.channels != first.channels:
                raise RecordingError(
                    f"channels {list(rec.channels)} differ from the dataset's "
                    f"{list(first.channels)}; map them with channel_map (file column → "
                    "dataset channel)",
                    file=rec.name,
                )
            if rec.sample_rate_hz != first.sample_rate_hz:
                raise RecordingError(
                    f"sample rate {rec.sample_rate_hz} Hz differs from the dataset's "
                    f"{first.sample_rate_hz} Hz",
                    file=rec.name,
                    field="sample_rate_hz",
                )
        object.__setattr__(self, "recordings", recordings)

    @property
    def channels(self) -> tuple[str, ...]:
        return self.recordings[0].channels

    @property
    def sample_rate_hz(self) -> float:
        return self.recordings[0].sample_rate_hz

    @property
    def groups(self) -> tuple[str, ...]:
        """The distinct groups, sorted."""
        return tuple(sorted({r.group for r in self.recordings}))

    @property
    def labels(self) -> frozenset[str]:
        return frozenset().union(*(r.labels for r in self.recordings))

    def __len__(self) -> int:
        return len(self.recordings)

    def __iter__(self):
        return iter(self.recordings)

    def select(self, names: Iterable[str]) -> Dataset:
        """The sub-dataset of the recordings named ``names`` (in this dataset's order)."""
        wanted = set(names)
        return Dataset(tuple(r for r in self.recordings if r.name in wanted), self.name)
