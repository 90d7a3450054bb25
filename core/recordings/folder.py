"""The folder format of SPEC §2: ``labels.json`` beside one CSV (or NPZ, Parquet) per recording.

``labels.json`` is a JSON list with one entry per recording::

    [{"file": "part03_rec2.csv", "group": "part03", "sample_rate_hz": 250,
      "events": [{"label": "snap", "index": 612}, {"label": "slip", "t": 3.1}]}, ...]

``file`` (a plain file name in the folder, .csv, .npz or .parquet) and ``group`` (a
non-blank string) are required; ``events`` is a list, possibly empty or left out;
``sample_rate_hz`` is optional when the file has a time column. ``time_column``,
``time_unit``, ``channel_map`` and ``resample`` say how to read the file
(:mod:`.options`). Events and other keys follow :mod:`.labels`: an event gives its sample
``index``, its time ``t`` in seconds from the first sample, or both (agreeing to within
half a sample); keys the format does not know are kept as ``attributes``.
"""

from __future__ import annotations

import csv
import io
import json
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from .formats import SUFFIXES, read_table
from .labels import attributes_of, check_attributes, event_dicts, kind, parse_events, short
from .labels import resolve_events as _resolve
from .model import Dataset, Recording, RecordingError
from .options import (
    DEFAULT_OPTIONS,
    OPTION_KEYS,
    ReadOptions,
    apply_channel_map,
    conform_rate,
    read_options,
)
from .readers import TIME_COLUMNS, Source, check_sample_rate

LABELS_FILE = "labels.json"

_ENTRY_KEYS = frozenset({"file", "group", "sample_rate_hz", "events", "attributes"}
                        | OPTION_KEYS)
_REQUIRED_KEYS = ("file", "group")
_kind, _short = kind, short


# --------------------------------------------------------------------------- writing


def labels_entry(recording: Recording, file: str) -> dict:
    """The labels.json entry describing ``recording`` stored as ``file``; attributes are
    written back as the entry's and the events' own keys, as their source gave them."""
    return {
        "file": file,
        "group": recording.group,
        "sample_rate_hz": recording.sample_rate_hz,
        **recording.attributes,
        "events": [{**e.pop("attributes", {}), **e} for e in event_dicts(recording.events)],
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


# --------------------------------------------------------------------------- checks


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
    events: Sequence[Mapping] | None,
    sample_rate_hz: float | None = None,
    topic: str | None = None,
    attributes: Mapping | None = None,
    options: ReadOptions = DEFAULT_OPTIONS,
    target_rate_hz: float | None = None,
) -> Recording:
    """One recording from an uploaded ``source`` (path, bytes or binary file object).

    ``file`` is its name (the suffix picks the reader; errors and the recording's
    ``name`` use it); ``events`` is a list of event objects as in labels.json
    (:func:`~core.recordings.labels.parse_events`), ``attributes`` the recording's.
    ``sample_rate_hz`` is the file's own rate (needed without a time column, unless
    ``target_rate_hz``, the dataset's rate, applies); a file at another rate than
    ``target_rate_hz`` is refused unless ``options.resample``
    (:func:`~core.recordings.options.conform_rate`). Errors about the arguments name
    ``group``, ``sample_rate_hz``, ``events[k].…``, ``attributes.…`` or the option in
    ``field``. ``topic`` selects the topic of a ROS 2 bag (.mcap, .db3, or a .zip of the
    bag directory); see :func:`~core.recordings.formats.read_table`.
    """
    if not isinstance(file, str) or not file:
        raise RecordingError("a file name is required", field="file")
    group = _check_group(group, file)
    rate = check_sample_rate(sample_rate_hz, file=file)
    specs = parse_events([] if events is None else events, file)
    attributes = check_attributes({} if attributes is None else attributes, file=file)
    table = read_table(source, file=file, sample_rate_hz=rate, topic=topic,
                       time=options.time_spec(target_rate_hz))
    table = apply_channel_map(table, options.channel_map, file)
    resolved = _resolve(specs, table.n_samples, table.sample_rate_hz, file, t0=table.t0)
    table, resolved = conform_rate(table, resolved, target_rate_hz, options.resample, file)
    return Recording(
        name=file,
        data=table.data,
        channels=table.channels,
        sample_rate_hz=table.sample_rate_hz,
        group=group,
        events=resolved,
        attributes=attributes,
        t0=table.t0,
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
                 name: str = "archive", target_rate_hz: float | None = None,
                 ) -> list[tuple[str, bytes, Recording, dict]]:
    """The folder format from an archive (a bulk upload): ``labels`` is labels.json's
    bytes, ``member(file)`` a listed file's bytes or None if the archive lacks it.
    ``target_rate_hz`` is the dataset's rate (default: the first recording's).

    Returns ``(file, raw bytes, recording, reading options)`` per listed file (the
    options as :func:`entry_options` gives them), validated exactly as :func:`load_folder`
    does (and the recordings must form one :class:`Dataset`).
    """
    raw: dict[str, bytes] = {}

    def source(file: str, k: int) -> bytes:
        data = member(file)
        if data is None:
            raise RecordingError(f"{file!r} is listed but not in the archive",
                                 file=LABELS_FILE, field=f"[{k}].file")
        raw[file] = data
        return data

    entries = _parse_labels(labels)
    recordings = _load_listed(entries, source, target_rate_hz)
    Dataset(tuple(recordings), name=name)  # shared channels and rate, or a clear error
    return [(r.name, raw[r.name], r, entry_options(e))
            for r, e in zip(recordings, entries, strict=True)]


def entry_options(entry: Mapping) -> dict:
    """How a labels entry (or decoded upload) says to read its file: ``sample_rate_hz`` and
    the :data:`~core.recordings.options.OPTION_KEYS` it gives (what an export writes back)."""
    return {key: entry[key] for key in ("sample_rate_hz", *sorted(OPTION_KEYS))
            if entry.get(key) is not None}


def _load_listed(entries: list, source_of: Callable[[str, int], Source],
                 target_rate_hz: float | None = None) -> list[Recording]:
    """The listed recordings, each at ``target_rate_hz`` (default: the first one's rate)."""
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
            rec = load_recording(
                source_of(file, k), file=file, group=entry["group"],
                events=entry.get("events"), sample_rate_hz=entry.get("sample_rate_hz"),
                attributes=attributes_of(entry, _ENTRY_KEYS, file=LABELS_FILE),
                options=read_options(entry, file=LABELS_FILE), target_rate_hz=target_rate_hz,
            )
            recordings.append(rec)
            target_rate_hz = rec.sample_rate_hz if target_rate_hz is None else target_rate_hz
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
    attributes_of(entry, _ENTRY_KEYS, file=LABELS_FILE, where=f"[{k}].")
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
        parse_events(entry.get("events", []), LABELS_FILE)
        read_options(entry, file=LABELS_FILE)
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
