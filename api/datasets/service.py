"""Dataset and recording use cases. Services flush but never commit: the request does.

An upload is parsed and validated completely (core.recordings) before anything is stored;
the raw bytes and the normalised array then go to the content-addressed store, and only
then is the row added — so bad input leaves no row and no file, and a crash before the
commit leaves only unreferenced blobs for the sweeper.
"""

from __future__ import annotations

import hashlib
import json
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
from core.recordings.folder import load_archive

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
        raise UnsupportedMediaType(
            f"unsupported recording type {suffix or upload.content_type or 'unknown'!r}; "
            "send .csv, .npz, .parquet, or a ROS 2 bag (.mcap, .db3, or a zipped bag "
            "directory) with a topic", field="file")
    return suffix


def parse_events(text: str | None) -> list[dict]:
    if text is None or not text.strip():
        return []
    try:
        events = json.loads(text)
    except json.JSONDecodeError as exc:
        raise Unprocessable(f"events is not JSON: {exc.msg} at {exc.pos}",
                            field="events") from None
    if not isinstance(events, list):
        raise Unprocessable("events must be a JSON list of {label, index | t}", field="events")
    return events


def parse_recording(source, *, name: str, group: str | None, events: list[dict],
                    dataset: Dataset, topic: str | None) -> CoreRecording:
    """Read and validate one recording against the dataset (channels and rate)."""
    if not group or not group.strip():
        raise Unprocessable("group is required (the part or object recorded)", field="group")
    if len(group.strip()) > 200:
        raise Unprocessable("group is longer than 200 characters", field="group")
    try:
        rec = load_recording(source, file=name, group=group.strip(), events=events,
                             sample_rate_hz=dataset.sample_rate_hz, topic=topic)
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
                            f"{list(dataset.channels)}", file=name, field="channels")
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
                  store_raw) -> Recording:
    """Store the raw bytes (``store_raw()``) and the array, then add the row."""
    store_raw()
    array = put_array(store, rec)
    if dataset.channels is None:
        dataset.channels = list(rec.channels)
    if dataset.sample_rate_hz is None:
        dataset.sample_rate_hz = rec.sample_rate_hz
    row = Recording(workspace_id=dataset.workspace_id, dataset_id=dataset.id, sha256=sha256,
                    format=fmt, array_sha256=array.sha256, group=rec.group,
                    events=[{"label": e.label, "index": e.index} for e in rec.events],
                    n_samples=rec.n_samples, channels=list(rec.channels),
                    sample_rate_hz=rec.sample_rate_hz, original_name=original_name)
    session.add(row)
    session.flush()
    return row


def ingest_upload(session: Session, store: ArtifactStore, dataset: Dataset,
                  upload: UploadedFile, fields: dict[str, str]) -> tuple[Recording, bool]:
    """One uploaded recording: (row, created). Identical bytes → the existing row."""
    topic = fields.get("topic") or None
    suffix = upload_suffix(upload, topic)
    existing = repository.recording_with_content(session, dataset.id, upload.sha256)
    if existing is not None:
        return existing, False
    name = upload.filename or f"upload{suffix}"
    if PurePosixPath(name).suffix.lower() != suffix:
        name = f"{name}{suffix}"
    rec = parse_recording(upload.temp_path, name=name, group=fields.get("group"),
                          events=parse_events(fields.get("events")), dataset=dataset,
                          topic=topic)
    row = add_recording(
        session, store, dataset, rec, sha256=upload.sha256, fmt=FORMATS[suffix],
        original_name=upload.filename,
        store_raw=lambda: store.commit_temp(upload.temp_path, upload.sha256, upload.size))
    return row, True


def relabel(session: Session, row: Recording, patch: RecordingPatch) -> Recording:
    if patch.group is not None:
        row.group = patch.group
    if patch.events is not None:
        events = []
        for k, e in enumerate(patch.events):
            index = e.index if e.index is not None else round(e.t * row.sample_rate_hz)
            if not 0 <= index < row.n_samples:
                raise Unprocessable(f"event index {index} out of range 0..{row.n_samples - 1}",
                                    field=f"events[{k}]")
            events.append({"label": e.label, "index": int(index)})
        row.events = sorted(events, key=lambda e: (e["index"], e["label"]))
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
                                  name=dataset.name)
        except RecordingError as exc:
            raise as_problem(exc) from None
    for file, _, rec in listed:
        check_against(dataset, rec, file)
        limits.check_recording(settings, rec, file)
    rows, created = [], 0
    for file, raw, rec in listed:
        sha = hashlib.sha256(raw).hexdigest()
        existing = repository.recording_with_content(session, dataset.id, sha)
        if existing is not None:
            rows.append(existing)
            continue
        fmt = FORMATS[PurePosixPath(file).suffix.lower()]
        rows.append(add_recording(session, store, dataset, rec, sha256=sha, fmt=fmt,
                                  original_name=file,
                                  store_raw=lambda raw=raw: store.put_bytes(raw)))
        created += 1
    return rows, created


def plot_png(store: ArtifactStore, row: Recording) -> bytes:
    """The recording's channels and events as a PNG (from its normalised array)."""
    from core.plots import recording_figure
    from core.report import figure_png

    with store.open(row.array_sha256) as handle:
        data = np.load(handle, allow_pickle=False)
    events = [(e["label"], e["index"]) for e in row.events]
    title = f"{row.original_name or row.id} · group {row.group}"
    return figure_png(recording_figure(data, row.channels, row.sample_rate_hz, events, title))


def referenced_blobs(session: Session) -> set[str]:
    """Every content address a row still refers to (what the sweeper must keep)."""
    from sqlalchemy import select

    from api.db import Job, ModelVersion

    rows = [*session.execute(select(Recording.sha256, Recording.array_sha256)),
            *session.execute(select(Job.prepared_sha256, Job.samples_sha256, Job.result_sha256,
                                    Job.report_sha256)),
            *session.execute(select(ModelVersion.bundle_sha256))]
    return {sha for row in rows for sha in row if sha is not None}
