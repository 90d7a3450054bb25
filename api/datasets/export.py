"""A dataset as a zip of the folder format (``GET /v1/datasets/{id}/export``).

CSV, NPZ and Parquet recordings are written as the bytes that were uploaded, with the
options they were read with, so importing the zip gives recordings with the same sha256,
group, events and attributes. Formats the folder format cannot list (ROS 2 bags) are
written as CSV from the stored array (a ``t`` column in seconds, then the channels).
"""

from __future__ import annotations

import json
import re
import tempfile
import zipfile
from collections.abc import Iterator, Sequence
from pathlib import Path, PurePosixPath
from typing import IO

import numpy as np

from api.db import Recording
from api.storage import ArtifactStore
from core.recordings import LABELS_FILE
from core.recordings import Recording as CoreRecording
from core.recordings.folder import write_csv

#: formats written back as uploaded (the folder format lists them)
RAW_FORMATS = {"csv": ".csv", "npz": ".npz", "parquet": ".parquet"}
CHUNK = 1 << 20


def export_zip(store: ArtifactStore, rows: Sequence[Recording]) -> IO[bytes]:
    """A temporary file holding the zip (positioned at 0); the caller closes it."""
    out = tempfile.TemporaryFile()
    names: set[str] = set()
    entries = []
    with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for row in rows:
            raw = row.format in RAW_FORMATS
            name = member_name(row, RAW_FORMATS.get(row.format, ".csv"), names)
            if raw:
                with store.open(row.sha256) as handle, archive.open(name, "w") as member:
                    while chunk := handle.read(CHUNK):
                        member.write(chunk)
            else:
                archive.writestr(name, _array_csv(store, row))
            entries.append(entry_of(row, name, raw))
        archive.writestr(LABELS_FILE, json.dumps(entries, indent=1) + "\n")
    out.seek(0)
    return out


def entry_of(row: Recording, name: str, raw: bool) -> dict:
    """The labels.json entry of a stored recording: group, reading options, attributes
    (as the entry's own keys) and events (their attributes as the events' own keys; by
    ``t`` for a resampled file, else by ``index``)."""
    options = dict(row.read_options or {}) if raw else {}
    if "sample_rate_hz" not in options and not options.get("resample"):
        options["sample_rate_hz"] = row.sample_rate_hz
    # a resampled file's events go back as times: its own samples are not the stored ones,
    # and a time maps back to the same stored sample however the rates compare
    resampled = bool(options.get("resample"))
    events = [{**e.get("attributes", {}), "label": e["label"],
               **({"t": e["index"] / row.sample_rate_hz} if resampled
                  else {"index": e["index"]})} for e in row.events]
    return {"file": name, "group": row.group, **options, **(row.attributes or {}),
            "events": events}


def member_name(row: Recording, suffix: str, taken: set[str]) -> str:
    """A plain, unique member name from the original name's stem (else the id)."""
    stem = PurePosixPath(row.original_name or "").stem
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", stem).strip("._") or row.id
    name, k = f"{stem}{suffix}", 1
    while name in taken:
        k += 1
        name = f"{stem}-{k}{suffix}"
    taken.add(name)
    return name


def _array_csv(store: ArtifactStore, row: Recording) -> bytes:
    with store.open(row.array_sha256) as handle:
        data = np.load(handle, allow_pickle=False)
    rec = CoreRecording(name=row.id, data=data, channels=tuple(row.channels),
                        sample_rate_hz=row.sample_rate_hz, group=row.group)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "r.csv"
        write_csv(rec, path)
        return path.read_bytes()


def chunks(handle: IO[bytes]) -> Iterator[bytes]:
    """The file's bytes in chunks, closing it at the end."""
    with handle:
        while chunk := handle.read(CHUNK):
            yield chunk
