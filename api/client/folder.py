"""Upload a folder of the folder format (SPEC §2) through the zip import route.

The folder goes up as zips of ``labels.json`` and the files it names — the import route
reads them exactly as ``transient train DIR`` reads the folder, attributes and per-file
options included, so nothing is translated here: each entry of ``labels.json`` is sent as
it is. Large folders go in batches of at most ``batch_bytes`` of files (one zip each,
built in a temporary file and streamed), so no request nears the server's upload limit.
Each batch is all or nothing; the import is idempotent (recordings already stored come
back as ``existing``), so running it again after an error carries on where it stopped.
"""

from __future__ import annotations

import json
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING

from api.datasets.schemas import ImportOut

if TYPE_CHECKING:
    from . import Client

LABELS = "labels.json"
#: the default bytes of files per zip (the server's default upload limit is 1 GiB)
BATCH_BYTES = 256 << 20


class FolderError(ValueError):
    """The folder cannot be sent: no readable labels.json, or a file it names is missing."""


def read_entries(folder: Path) -> list[dict]:
    """The entries of ``folder/labels.json``, each naming an existing file of the folder."""
    path = folder / LABELS
    try:
        entries = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise FolderError(f"{path}: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise FolderError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise FolderError(f"{path}: expected a JSON array of objects, one per file")
    for k, entry in enumerate(entries):
        name = entry.get("file")
        if not isinstance(name, str) or PurePosixPath(name).name != name or name in ("", "."):
            raise FolderError(f"{path}, entry [{k}]: 'file' must name a file in {folder}")
        if not (folder / name).is_file():
            raise FolderError(f"{path}, entry [{k}]: no file {name!r} in {folder}")
    return entries


def batches(folder: Path, entries: list[dict], batch_bytes: int) -> list[list[dict]]:
    """Consecutive runs of entries whose files add up to at most ``batch_bytes`` (a file
    larger than that goes alone)."""
    out: list[list[dict]] = []
    size = 0
    for entry in entries:
        length = (folder / entry["file"]).stat().st_size
        if not out or (size + length > batch_bytes and out[-1]):
            out.append([])
            size = 0
        out[-1].append(entry)
        size += length
    return out


def write_zip(folder: Path, entries: list[dict], target: Path) -> Path:
    with zipfile.ZipFile(target, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(LABELS, json.dumps(entries, indent=1))
        for name in dict.fromkeys(e["file"] for e in entries):
            archive.write(folder / name, name)
    return target


def import_folder(client: Client, dataset_id: str, folder: Path, *,
                  progress: Callable[[str, int, int], None] | None = None,
                  batch_bytes: int | None = None) -> ImportOut:
    """Import ``folder`` into the dataset; ``progress(label, bytes_sent, total)`` hears of
    each batch's upload. Returns the recordings of every batch."""
    entries = read_entries(folder)
    if not entries:
        raise FolderError(f"{folder / LABELS} lists no file")
    planned = batches(folder, entries, batch_bytes or BATCH_BYTES)
    created = existing = 0
    recordings = []
    with tempfile.TemporaryDirectory(prefix="transient-upload-") as scratch:
        for k, batch in enumerate(planned, 1):
            label = f"batch {k}/{len(planned)}" if len(planned) > 1 else folder.name
            archive = write_zip(folder, batch, Path(scratch) / f"batch{k}.zip")
            report = None if progress is None else (
                lambda done, total, label=label: progress(label, done, total or 0))
            result = client.import_archive(dataset_id, archive, progress=report)
            archive.unlink()
            created += result.created
            existing += result.existing
            recordings.extend(result.recordings)
    return ImportOut(created=created, existing=existing, recordings=recordings)
