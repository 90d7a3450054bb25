"""Stored recordings as ``core`` recordings: arrays memory-mapped from the artifact store,
named as a job names them (what a job trains on and an evaluation replays)."""

from __future__ import annotations

import numpy as np

from api.db import Recording
from api.storage import ArtifactStore
from core.recordings import Event
from core.recordings import Recording as CoreRecording


def recording_names(rows: list[Recording]) -> list[str]:
    """Each row's name in a job: its original name, or with its id where names repeat."""
    names = [row.original_name or row.id for row in rows]
    repeated = {n for n in names if names.count(n) > 1}
    return [f"{n}#{row.id[:8]}" if n in repeated else n for n, row in zip(names, rows,
                                                                           strict=True)]


def core_recordings(store: ArtifactStore, rows: list[Recording]) -> list[CoreRecording]:
    """The rows (one dataset's, in upload order) as ``core`` recordings, arrays
    memory-mapped from the store."""
    recordings = []
    for name, row in zip(recording_names(rows), rows, strict=True):
        data = np.load(store.path_of(row.array_sha256), mmap_mode="r", allow_pickle=False)
        events = tuple(Event(e["label"], int(e["index"])) for e in row.events)
        recordings.append(CoreRecording(name, data, tuple(row.channels), row.sample_rate_hz,
                                        row.group, events))
    return recordings
