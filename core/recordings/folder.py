"""The folder format of SPEC §2: ``labels.json`` beside one CSV (or NPZ) per recording."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from .model import Recording

LABELS_FILE = "labels.json"


def labels_entry(recording: Recording, file: str) -> dict:
    """The labels.json entry describing ``recording`` stored as ``file``."""
    return {
        "file": file,
        "group": recording.group,
        "sample_rate_hz": recording.sample_rate_hz,
        "events": [{"label": e.label, "index": e.index} for e in recording.events],
    }


def write_csv(recording: Recording, path: Path) -> None:
    """Write one recording as CSV with a time column ``t`` in seconds, then its channels."""
    t = np.arange(recording.n_samples, dtype=np.float64) / recording.sample_rate_hz
    columns = {"t": t}
    columns.update({name: recording.data[:, k] for k, name in enumerate(recording.channels)})
    pacsv.write_csv(pa.table(columns), path, pacsv.WriteOptions(quoting_style="none"))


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
