"""The folder format of SPEC §2: ``labels.json`` beside one CSV (or NPZ, Parquet) per recording.

``labels.json`` is a JSON list with one entry per recording::

    [{"file": "part03_rec2.csv", "group": "part03", "sample_rate_hz": 250,
      "events": [{"label": "snap", "index": 612}, {"label": "slip", "t": 3.1}]}, ...]

``file`` (a plain file name in the folder, .csv, .npz or .parquet), ``group`` (a non-blank string)
and ``events`` (a list, possibly empty) are required; ``sample_rate_hz`` is optional when
the file has a time column. An event gives its sample ``index`` or its time ``t`` in
seconds, never both. Unknown keys are refused (they are usually typos).
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from .model import Dataset, Event, Recording, RecordingError
from .readers import SUFFIXES, TIME_COLUMNS, Source, Table, check_sample_rate, read_table

LABELS_FILE = "labels.json"

_ENTRY_KEYS = frozenset({"file", "group", "sample_rate_hz", "events"})
_REQUIRED_KEYS = ("file", "group", "events")
_EVENT_KEYS = frozenset({"label", "index", "t"})


# --------------------------------------------------------------------------- writing


def labels_entry(recording: Recording, file: str) -> dict:
    """The labels.json entry describing ``recording`` stored as ``file``."""
    return {
        "file": file,
        "group": recording.group,
        "sample_rate_hz": recording.sample_rate_hz,
        "events": [{"label": e.label, "index": e.index} for e in recording.events],
    }


def write_csv(recording: Recording, path: Path) -> None:
    """Write one recording as CSV with a time column ``t`` in seconds, then its channels.

    Floats are written in their shortest round-trip form, so :func:`load_folder` gives the
    identical arrays back. Channel names the CSV format cannot carry back unchanged
    (``t``/``timestamp``, blank, surrounding whitespace, line breaks) are refused.
    """
    for name in recording.channels:
        if name in TIME_COLUMNS or not name.strip() or name != name.strip() or re.search(
            r"[\r\n]", name
        ):
            raise RecordingError(
                f"channel name {name!r} cannot be written as a CSV column",
                file=recording.name,
                column=name,
            )
    header = io.StringIO()
    csv.writer(header, lineterminator="\n").writerow(["t", *recording.channels])
    t = np.arange(recording.n_samples, dtype=np.float64) / recording.sample_rate_hz
    columns = {"t": t}
    columns.update({name: recording.data[:, k] for k, name in enumerate(recording.channels)})
    with open(path, "wb") as f:
        f.write(header.getvalue().encode("utf-8"))
        pacsv.write_csv(
            pa.table(columns), f, pacsv.WriteOptions(include_header=False, quoting_style="none")
        )


def write_folder(recordings: Iterable[Recording], directory: str | Path) -> Path:
    """Write recordings in the folder format: one ``<name>.csv`` each and ``labels.json``.

    The recording's ``name`` becomes the file stem; names must be unique.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    entries = []
    seen: set[str] = set()
    for rec in recordings:
        stem = Path(rec.name).stem
        if stem in seen:
            raise ValueError(f"duplicate recording name {stem!r}")
        seen.add(stem)
        file = f"{stem}.csv"
        write_csv(rec, directory / file)
        entries.append(labels_entry(rec, file))
    (directory / LABELS_FILE).write_text(json.dumps(entries, indent=1) + "\n")
    return directory


# --------------------------------------------------------------------------- events


@dataclass(frozen=True)
class _EventSpec:
    """An event as given: its label and exactly one of ``index`` and ``t`` (seconds)."""

    label: str
    index: int | None
    t: float | None


def _parse_events(events: object, file: str | None) -> tuple[_EventSpec, ...]:
    """Check the structure of an events list; fields are named ``events[k].key``."""
    if isinstance(events, str | bytes) or not isinstance(events, Sequence):
        raise RecordingError(f"events must be a list, got {_kind(events)}", file=file,
                             field="events")
    specs = []
    for k, event in enumerate(events):
        where = f"events[{k}]"
        if not isinstance(event, Mapping):
            raise RecordingError(f"an event must be an object, got {_kind(event)}", file=file,
                                 field=where)
        for key in event:
            if key not in _EVENT_KEYS:
                raise RecordingError(f"unknown key {_short(key)}; an event has label and "
                                     "index or t", file=file, field=f"{where}.{key}")
        label = event.get("label")
        if not isinstance(label, str) or not label.strip():
            raise RecordingError(
                "missing label" if label is None
                else f"label must be a non-blank string, got {_short(label)}",
                file=file, field=f"{where}.label",
            )
        has_index, has_t = "index" in event, "t" in event
        if has_index == has_t:
            raise RecordingError(
                "give exactly one of index and t" + (" (both given)" if has_index else ""),
                file=file, field=where,
            )
        index = t = None
        if has_index:
            index = event["index"]
            if isinstance(index, bool) or not isinstance(index, int | np.integer):
                raise RecordingError(f"index must be an integer, got {_short(index)}",
                                     file=file, field=f"{where}.index")
            index = int(index)
        else:
            t = event["t"]
            if isinstance(t, bool) or not isinstance(t, int | float | np.integer | np.floating):
                raise RecordingError(f"t must be a number of seconds, got {_short(t)}",
                                     file=file, field=f"{where}.t")
            try:
                t = float(t)
            except OverflowError:
                t = math.inf
            if not math.isfinite(t):
                raise RecordingError(f"t must be finite, got {_short(event['t'])}", file=file,
                                     field=f"{where}.t")
        specs.append(_EventSpec(label, index, t))
    return tuple(specs)


def _resolve_events(specs: Sequence[_EventSpec], table: Table, file: str) -> tuple[Event, ...]:
    """Sample indices on the table's time base: nearest sample to ``t0 + k / rate``."""
    n = table.n_samples
    resolved: list[Event] = []
    seen: dict[tuple[str, int], int] = {}
    for k, spec in enumerate(specs):
        if spec.index is not None:
            index = spec.index
            if not 0 <= index < n:
                raise RecordingError(f"event index {index} out of range 0..{n - 1}", file=file,
                                     field=f"events[{k}].index")
        else:
            position = (spec.t - table.t0) * table.sample_rate_hz
            if not -0.5 <= position < n - 0.5:
                end = table.t0 + (n - 1) / table.sample_rate_hz
                raise RecordingError(
                    f"event t = {spec.t!r} s lies outside the recording "
                    f"({table.t0:g} … {end:g} s)",
                    file=file, field=f"events[{k}].t",
                )
            index = math.floor(position + 0.5)  # nearest sample, halves round up
        key = (spec.label, index)
        if key in seen:
            raise RecordingError(
                f"duplicate event {spec.label!r} at sample {index} (same as events[{seen[key]}])",
                file=file, field=f"events[{k}]",
            )
        seen[key] = k
        resolved.append(Event(spec.label, index))
    return tuple(resolved)


def _check_group(group: object, file: str | None) -> str:
    if not isinstance(group, str) or not group.strip():
        raise RecordingError(f"group must be a non-blank string, got {_short(group)}",
                             file=file, field="group")
    return group


# --------------------------------------------------------------------------- loading


def load_recording(
    source: Source,
    *,
    file: str,
    group: str,
    events: Sequence[Mapping],
    sample_rate_hz: float | None = None,
    topic: str | None = None,
) -> Recording:
    """One recording from an uploaded ``source`` (path, bytes or binary file object).

    ``file`` is its name (the suffix picks the reader; errors and the recording's
    ``name`` use it); ``events`` is a list of ``{label, index}`` or ``{label, t}`` dicts as
    in labels.json. Event times ``t`` map to the nearest sample on the file's time base
    (``t0`` of its time column, 0 without one). Errors about the arguments name
    ``group``, ``sample_rate_hz`` or ``events[k].…`` in ``field``. ``topic`` selects the
    topic of a ROS 2 bag (.mcap, .db3, or a .zip of the bag directory); see
    :func:`~core.recordings.readers.read_table`.
    """
    if not isinstance(file, str) or not file:
        raise RecordingError("a file name is required", field="file")
    group = _check_group(group, file)
    rate = check_sample_rate(sample_rate_hz, file=file)
    specs = _parse_events(events, file)
    table = read_table(source, file=file, sample_rate_hz=rate, topic=topic)
    return Recording(
        name=file,
        data=table.data,
        channels=table.channels,
        sample_rate_hz=table.sample_rate_hz,
        group=group,
        events=_resolve_events(specs, table, file),
    )


def load_folder(directory: str | Path) -> Dataset:
    """The dataset of a folder in the format of SPEC §2, named after the folder.

    Only the files listed in ``labels.json`` are read, in its order; other CSV/NPZ files
    in the folder are ignored. File names must be plain names inside the folder (no path
    separators, no ``..``, no symlink leading outside). Problems in ``labels.json`` raise
    :class:`RecordingError` with ``file="labels.json"`` and ``field`` such as
    ``[3].events[0].index``; problems inside a recording name that file and its row and
    column. Nothing is written.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise RecordingError(f"{directory} is not a directory", file=str(directory))
    root = directory.resolve()
    entries = _read_labels(directory / LABELS_FILE)
    return Dataset(_load_listed(entries, lambda file, k: _entry_path(root, file, k)),
                   name=root.name)


def load_archive(labels: bytes, member: Callable[[str], bytes | None],
                 name: str = "archive") -> list[tuple[str, bytes, Recording]]:
    """The folder format from an archive (a bulk upload): ``labels`` is labels.json's
    bytes, ``member(file)`` a listed file's bytes or None if the archive lacks it.

    Returns ``(file, raw bytes, recording)`` per listed file, validated exactly as
    :func:`load_folder` does (and the recordings must form one :class:`Dataset`).
    """
    raw: dict[str, bytes] = {}

    def source(file: str, k: int) -> bytes:
        data = member(file)
        if data is None:
            raise RecordingError(f"{file!r} is listed but not in the archive",
                                 file=LABELS_FILE, field=f"[{k}].file")
        raw[file] = data
        return data

    recordings = _load_listed(_parse_labels(labels), source)
    Dataset(tuple(recordings), name=name)  # shared channels and rate, or a clear error
    return [(r.name, raw[r.name], r) for r in recordings]


def _load_listed(entries: list, source_of: Callable[[str, int], Source]) -> list[Recording]:
    checked = []
    seen: dict[str, int] = {}
    for k, entry in enumerate(entries):
        file = _check_entry(entry, k)
        if file in seen:
            raise RecordingError(f"{file!r} is listed twice (also [{seen[file]}])",
                                 file=LABELS_FILE, field=f"[{k}].file")
        seen[file] = k
        checked.append((file, entry))
    recordings = []
    for k, (file, entry) in enumerate(checked):
        try:
            recordings.append(load_recording(
                source_of(file, k), file=file, group=entry["group"], events=entry["events"],
                sample_rate_hz=entry.get("sample_rate_hz"),
            ))
        except RecordingError as exc:
            raise _relocate(exc, k) from None
    return recordings


def _read_labels(path: Path) -> list:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise RecordingError("missing: the folder needs a labels.json", file=LABELS_FILE) from None
    except OSError as exc:
        raise RecordingError(f"cannot be read: {exc}", file=LABELS_FILE) from None
    return _parse_labels(raw)


def _parse_labels(raw: bytes) -> list:
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise RecordingError(f"not UTF-8 text (bad byte at offset {exc.start})",
                             file=LABELS_FILE) from None
    try:
        entries = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RecordingError(f"invalid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}",
                             file=LABELS_FILE) from None
    except (ValueError, RecursionError) as exc:  # e.g. too many digits, too deeply nested
        raise RecordingError(f"invalid JSON: {_short(str(exc), 120)}", file=LABELS_FILE) from None
    if not isinstance(entries, list):
        raise RecordingError(f"must be a JSON list of entries, got {_kind(entries)}",
                             file=LABELS_FILE)
    if not entries:
        raise RecordingError("lists no recordings", file=LABELS_FILE)
    return entries


def _check_entry(entry: object, k: int) -> str:
    """Structural checks of one labels.json entry (everything but the file's content)."""
    if not isinstance(entry, dict):
        raise RecordingError(f"an entry must be an object, got {_kind(entry)}",
                             file=LABELS_FILE, field=f"[{k}]")
    for key in entry:
        if key not in _ENTRY_KEYS:
            raise RecordingError(
                f"unknown key {_short(key)}; an entry has {', '.join(sorted(_ENTRY_KEYS))}",
                file=LABELS_FILE, field=f"[{k}].{key}",
            )
    for key in _REQUIRED_KEYS:
        if key not in entry:
            raise RecordingError(f"missing key {key!r}", file=LABELS_FILE, field=f"[{k}].{key}")
    file = entry["file"]
    if not isinstance(file, str) or not file.strip():
        raise RecordingError(f"file must be a non-blank string, got {_short(file)}",
                             file=LABELS_FILE, field=f"[{k}].file")
    if "/" in file or "\\" in file or "\0" in file or file in (".", "..") or ".." in file:
        raise RecordingError(
            f"{_short(file)} is not a plain file name (no path separators or '..')",
            file=LABELS_FILE, field=f"[{k}].file",
        )
    if Path(file).suffix.lower() not in SUFFIXES:
        raise RecordingError(
            f"{_short(file)}: unsupported file type; expected one of {', '.join(SUFFIXES)}",
            file=LABELS_FILE, field=f"[{k}].file",
        )
    try:
        _check_group(entry["group"], LABELS_FILE)
        check_sample_rate(entry.get("sample_rate_hz"), file=LABELS_FILE)
        _parse_events(entry["events"], LABELS_FILE)
    except RecordingError as exc:
        raise _relocate(exc, k) from None
    return file


def _entry_path(root: Path, file: str, k: int) -> Path:
    path = root / file
    where = {"file": LABELS_FILE, "field": f"[{k}].file"}
    if not path.exists() and not path.is_symlink():
        raise RecordingError(f"{file!r} does not exist in the folder", **where)
    resolved = path.resolve()
    if not resolved.is_relative_to(root):
        raise RecordingError(f"{file!r} leads outside the folder", **where)
    if not resolved.is_file():
        raise RecordingError(f"{file!r} is not a regular file", **where)
    return resolved


def _relocate(exc: RecordingError, k: int) -> RecordingError:
    """An error about a labels.json entry's value, located in labels.json as ``[k].…``."""
    if exc.field is None or re.split(r"[.\[]", exc.field, maxsplit=1)[0] not in _ENTRY_KEYS:
        return exc  # a problem inside the recording's own file
    problem = exc.problem
    if exc.file not in (None, LABELS_FILE):
        problem = f"{problem} (in {exc.file})"
    return RecordingError(problem, file=LABELS_FILE, field=f"[{k}].{exc.field}")


def _kind(value: object) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean",
            type(None): "null"}.get(type(value), type(value).__name__)


def _short(value: object, n: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= n else text[: n - 1] + "…"
