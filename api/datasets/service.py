"""Dataset and recording use cases. Services flush but never commit: the request does.

An upload is parsed and validated completely (core.recordings) before anything is stored;
the raw bytes and the normalised array then go to the content-addressed store, and only
then is the row added — so bad input leaves no row and no file, and a crash before the
commit leaves only unreferenced blobs for the sweeper.
"""

from __future__ import annotations

import hashlib
import json
import threading
from collections import OrderedDict
from pathlib import PurePosixPath

import numpy as np
from sqlalchemy.orm import Session

from api import limits
from api.db import Dataset, Recording
from api.errors import Conflict, Unprocessable, UnsupportedMediaType
from api.storage import ArtifactStore, Blob
from api.uploads.multipart import UploadedFile
from api.uploads.zipimport import open_zip_safely
from core.recordings import LABELS_FILE, RecordingError, load_recording
from core.recordings import Recording as CoreRecording
from core.recordings.folder import entry_options, load_archive
from core.recordings.labels import (
    check_attributes,
    event_dicts,
    parse_events,
    resolve_events,
)
from core.recordings.options import read_options

from . import repository
from .schemas import DatasetCreate, RecordingPatch

FORMATS = {".csv": "csv", ".npz": "npz", ".parquet": "parquet", ".mcap": "mcap",
           ".db3": "rosbag", ".zip": "rosbag-zip"}
CONTENT_TYPES = {"text/csv": ".csv", "application/vnd.apache.parquet": ".parquet"}


def create_dataset(session: Session, workspace_id: str, body: DatasetCreate) -> Dataset:
    if repository.dataset_named(session, workspace_id, body.name) is not None:
        raise Conflict(f"a dataset named {body.name!r} exists", field="name")
    if body.channels is not None and len(set(body.channels)) != len(body.channels):
        raise Unprocessable("channel names must be distinct", field="channels")
    row = Dataset(workspace_id=workspace_id, name=body.name, channels=body.channels,
                  sample_rate_hz=body.sample_rate_hz)
    session.add(row)
    session.flush()
    return row


def upload_suffix(upload: UploadedFile, topic: str | None) -> str:
    """The format of an upload from its name's suffix or its content type (415 if none)."""
    suffix = PurePosixPath(upload.filename or "").suffix.lower()
    if suffix not in FORMATS:
        suffix = CONTENT_TYPES.get((upload.content_type or "").split(";")[0].strip(), suffix)
    if suffix not in FORMATS or (suffix == ".zip" and not topic):
        if suffix == ".zip":
            found = "a .zip without a topic (a zip of the folder format goes to …/import)"
        elif suffix:
            found = f"a {suffix!r} file"
        else:
            found = (f"no file name suffix and the content type "
                     f"{upload.content_type or '(none)'!r}")
        raise UnsupportedMediaType(
            f"cannot tell the recording's format from {found}; expected a file name ending "
            "in .csv, .npz or .parquet (or the content type text/csv or "
            "application/vnd.apache.parquet), or a ROS 2 bag (.mcap, .db3, or a zipped bag "
            "directory) with a topic", field="file")
    return suffix


#: Form fields of an upload that hold JSON; the others are plain text.
JSON_FIELDS = ("events", "attributes", "channel_map")
MAX_GROUP = 200


def decode_fields(fields: dict[str, str]) -> dict:
    """An upload's text form fields as the values of a labels.json entry: ``events``,
    ``attributes`` and ``channel_map`` are JSON, ``sample_rate_hz`` a number, ``resample``
    a boolean (true/false/1/0/yes/no, "null" for unset); blank fields count as absent."""
    values: dict = {}
    for key in ("group", "time_column", "time_unit"):
        if (fields.get(key) or "").strip():
            values[key] = fields[key].strip()
    for key in JSON_FIELDS:
        text = fields.get(key)
        if text is None or not text.strip():
            continue
        try:
            values[key] = json.loads(text, parse_constant=_no_constant)
        except (ValueError, RecursionError) as exc:
            where = (f": {exc.msg} at character {exc.pos}"
                     if isinstance(exc, json.JSONDecodeError) else f": {exc}"[:200])
            raise Unprocessable(f"{key} is not valid JSON{where}; expected e.g. "
                                f"{_JSON_EXAMPLES[key]}", field=key) from None
    if (fields.get("sample_rate_hz") or "").strip():
        try:
            values["sample_rate_hz"] = float(fields["sample_rate_hz"])
        except ValueError:
            raise Unprocessable(f"sample_rate_hz must be a number of Hz, got "
                                f"{fields['sample_rate_hz'][:40]!r}",
                                field="sample_rate_hz") from None
    flag = (fields.get("resample") or "").strip().lower()
    if flag and flag != "null":  # Swagger's form sends an unset boolean as "null"
        if flag not in _BOOLEANS:
            raise Unprocessable(f"resample must be true or false, got "
                                f"{fields['resample'][:40]!r}", field="resample")
        values["resample"] = _BOOLEANS[flag]
    return values


_BOOLEANS = {"true": True, "1": True, "yes": True, "false": False, "0": False, "no": False}
_JSON_EXAMPLES = {"events": '[{"label": "snap", "index": 612}]',
                  "attributes": '{"operator": "anna"}',
                  "channel_map": '{"force_z": "Fz"}'}


def _no_constant(name: str) -> None:
    raise ValueError(f"{name} is not a JSON number")


def check_group(group: object) -> str:
    """A group as stored: a non-blank string of at most :data:`MAX_GROUP` characters."""
    if not isinstance(group, str) or not group.strip():
        raise Unprocessable("group is required (the part or object recorded)", field="group")
    if len(group.strip()) > MAX_GROUP:
        raise Unprocessable(f"group is longer than {MAX_GROUP} characters", field="group")
    return group.strip()


def parse_recording(source, *, name: str, values: dict, dataset: Dataset,
                    topic: str | None) -> CoreRecording:
    """Read and validate one recording against the dataset (channels and rate);
    ``values`` are the labels and options as in a labels.json entry."""
    group = check_group(values.get("group"))
    try:
        rec = load_recording(source, file=name, group=group, events=values.get("events"),
                             sample_rate_hz=values.get("sample_rate_hz"), topic=topic,
                             attributes=values.get("attributes"),
                             options=read_options(values, file=name),
                             target_rate_hz=dataset.sample_rate_hz)
    except RecordingError as exc:
        raise as_problem(exc) from None
    check_against(dataset, rec, name)
    return rec


def as_problem(exc: RecordingError) -> Unprocessable:
    return Unprocessable(str(exc), file=exc.file, row=exc.row, column=exc.column,
                         field=exc.field)


def check_against(dataset: Dataset, rec: CoreRecording, name: str) -> None:
    """A recording must have the dataset's channels and rate (once it has them)."""
    if dataset.channels is not None and list(rec.channels) != list(dataset.channels):
        raise Unprocessable(f"channels {list(rec.channels)} differ from the dataset's "
                            f"{list(dataset.channels)}; map the file's columns to them with "
                            "channel_map (a JSON object, file column → dataset channel)",
                            file=name, field="channels")
    if dataset.sample_rate_hz is not None and rec.sample_rate_hz != dataset.sample_rate_hz:
        raise Unprocessable(f"sample rate {rec.sample_rate_hz} Hz differs from the dataset's "
                            f"{dataset.sample_rate_hz} Hz", file=name, field="sample_rate_hz")


def put_array(store: ArtifactStore, rec: CoreRecording) -> Blob:
    """Store the recording's array as .npy (``np.save``), written straight into a temp
    file of the store and hashed from there: no in-memory copy of the array."""
    temp, out = store.new_temp()
    try:
        with out:
            np.save(out, np.ascontiguousarray(rec.data), allow_pickle=False)
        with temp.open("rb") as saved:
            sha256 = hashlib.file_digest(saved, "sha256").hexdigest()
        return store.commit_temp(temp, sha256)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise


def add_recording(session: Session, store: ArtifactStore, dataset: Dataset,
                  rec: CoreRecording, *, sha256: str, fmt: str, original_name: str | None,
                  store_raw, read_options: dict | None = None) -> Recording:
    """Store the raw bytes (``store_raw()``) and the array, then add the row."""
    store_raw()
    array = put_array(store, rec)
    if dataset.channels is None:
        dataset.channels = list(rec.channels)
    if dataset.sample_rate_hz is None:
        dataset.sample_rate_hz = rec.sample_rate_hz
    row = Recording(workspace_id=dataset.workspace_id, dataset_id=dataset.id, sha256=sha256,
                    format=fmt, array_sha256=array.sha256, group=rec.group,
                    events=event_dicts(rec.events), attributes=dict(rec.attributes),
                    t0=rec.t0, read_options=read_options or {},
                    n_samples=rec.n_samples, channels=list(rec.channels),
                    sample_rate_hz=rec.sample_rate_hz, original_name=original_name)
    session.add(row)
    session.flush()
    return row


def ingest_upload(session: Session, store: ArtifactStore, dataset: Dataset,
                  upload: UploadedFile, fields: dict[str, str]) -> tuple[Recording, bool]:
    """One uploaded recording: (row, created). Identical bytes with identical labels →
    the existing row; identical bytes with other labels → 409 (labels change by PATCH)."""
    topic = fields.get("topic") or None
    suffix = upload_suffix(upload, topic)
    name = upload.filename or f"upload{suffix}"
    if PurePosixPath(name).suffix.lower() != suffix:
        name = f"{name}{suffix}"
    values = decode_fields(fields)
    rec = parse_recording(upload.temp_path, name=name, values=values, dataset=dataset,
                          topic=topic)
    existing = repository.recording_with_content(session, dataset.id, upload.sha256)
    if existing is not None:
        check_same(existing, rec, name)
        return existing, False
    row = add_recording(
        session, store, dataset, rec, sha256=upload.sha256, fmt=FORMATS[suffix],
        original_name=upload.filename, read_options=entry_options(values),
        store_raw=lambda: store.commit_temp(upload.temp_path, upload.sha256, upload.size))
    return row, True


def check_same(row: Recording, rec: CoreRecording, name: str) -> None:
    """409 unless ``rec`` (the same bytes again) has the stored recording's labels and
    was read the same way."""
    read = (list(rec.channels), rec.n_samples, rec.sample_rate_hz)
    if read != (list(row.channels), row.n_samples, row.sample_rate_hz):
        raise Conflict(
            f"these bytes are stored already as recording {row.id}, read with other options "
            f"(channels {row.channels}, {row.n_samples} samples at {row.sample_rate_hz:g} "
            "Hz); delete it first to read them differently", file=name,
            existing_id=row.id)
    labels = (rec.group, event_dicts(rec.events), dict(rec.attributes))
    if labels != (row.group, row.events, row.attributes or {}):
        raise Conflict(
            f"these bytes are stored already as recording {row.id} with other labels (group, "
            f"events or attributes); to change its labels use PATCH /v1/recordings/{row.id}",
            file=name, existing_id=row.id)


def relabel(session: Session, row: Recording, patch: RecordingPatch) -> Recording:
    """PATCH: new group, events and/or attributes, validated exactly as on upload."""
    group = check_group(patch.group) if patch.group is not None else row.group
    try:
        events = row.events
        if patch.events is not None:
            specs = parse_events(patch.events, None)
            events = event_dicts(sorted(
                resolve_events(specs, row.n_samples, row.sample_rate_hz, None, t0=row.t0),
                key=lambda e: (e.index, e.label)))
        attributes = (row.attributes if patch.attributes is None
                      else check_attributes(patch.attributes, file=None))
    except RecordingError as exc:
        raise as_problem(exc) from None
    row.group, row.events, row.attributes = group, events, attributes
    session.flush()
    return row


def import_archive(session: Session, store: ArtifactStore, dataset: Dataset,
                   upload: UploadedFile, settings) -> tuple[list[Recording], int]:
    """A zip in the folder format (labels.json + files): every recording is validated
    before any is stored; already stored contents are returned, not duplicated.
    Returns (rows in labels.json order, how many were new)."""
    with open_zip_safely(upload.temp_path, max_members=settings.zip_max_members,
                         max_total_bytes=settings.zip_max_bytes,
                         max_ratio=settings.zip_max_ratio) as archive:
        names = set(archive.names())
        if LABELS_FILE not in names:
            raise Unprocessable("the zip has no labels.json at its top level",
                                file=LABELS_FILE)
        try:
            listed = load_archive(archive.read(LABELS_FILE),
                                  lambda f: archive.read(f) if f in names else None,
                                  name=dataset.name, target_rate_hz=dataset.sample_rate_hz)
        except RecordingError as exc:
            raise as_problem(exc) from None
    existing_rows = {}
    for file, raw, rec, _ in listed:
        check_against(dataset, rec, file)
        limits.check_recording(settings, rec, file)
        sha = hashlib.sha256(raw).hexdigest()
        existing = repository.recording_with_content(session, dataset.id, sha)
        if existing is not None:
            check_same(existing, rec, file)  # every one before anything is stored
            existing_rows[file] = existing
    rows, created = [], 0
    for file, raw, rec, options in listed:
        if file in existing_rows:
            rows.append(existing_rows[file])
            continue
        sha = hashlib.sha256(raw).hexdigest()
        fmt = FORMATS[PurePosixPath(file).suffix.lower()]
        rows.append(add_recording(session, store, dataset, rec, sha256=sha, fmt=fmt,
                                  original_name=file, read_options=options,
                                  store_raw=lambda raw=raw: store.put_bytes(raw)))
        created += 1
    return rows, created


#: renders at once across the process's request threads: a plot takes a core for a moment,
#: so a burst of plot requests queues here instead of starving every other route
_PLOT_RENDERS = threading.BoundedSemaphore(2)
_PLOT_CACHE_SIZE = 64  # PNGs of ~50–200 KB: at most ~13 MB per process
_plot_cache: OrderedDict[tuple, bytes] = OrderedDict()
_plot_cache_lock = threading.Lock()


def plot_png(store: ArtifactStore, row: Recording) -> bytes:
    """The recording's channels and events as a PNG (from its normalised array), downsampled
    to the pixels it fills and cached by content (the array's sha256 — the same bytes in
    any store —, the channels, rate, events and title): a second request for an unchanged
    recording renders nothing."""
    from core.plots import recording_figure
    from core.report import figure_png

    events = tuple((e["label"], int(e["index"])) for e in row.events)
    title = f"{row.original_name or row.id} · group {row.group}"
    key = (row.array_sha256, tuple(row.channels), float(row.sample_rate_hz), events, title)
    with _plot_cache_lock:
        if key in _plot_cache:
            _plot_cache.move_to_end(key)
            return _plot_cache[key]
    with _PLOT_RENDERS:
        with store.open(row.array_sha256) as handle:
            data = np.load(handle, allow_pickle=False)
        png = figure_png(recording_figure(data, row.channels, row.sample_rate_hz, events,
                                          title))
    with _plot_cache_lock:
        _plot_cache[key] = png
        while len(_plot_cache) > _PLOT_CACHE_SIZE:
            _plot_cache.popitem(last=False)
    return png


def referenced_blobs(session: Session) -> set[str]:
    """Every content address a row still refers to (what the sweeper must keep)."""
    from sqlalchemy import select

    from api.db import Job, ModelVersion

    rows = [*session.execute(select(Recording.sha256, Recording.array_sha256)),
            *session.execute(select(Job.prepared_sha256, Job.samples_sha256, Job.result_sha256,
                                    Job.report_sha256)),
            *session.execute(select(ModelVersion.bundle_sha256))]
    return {sha for row in rows for sha in row if sha is not None}
