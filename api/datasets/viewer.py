"""What a recording viewer reads: downsampled samples and suggested events.

Both work from the recording's normalised array, memory-mapped from the store (an
800,000-sample recording is never copied whole for a zoomed range). Services never
commit: the routes release SQLite's write lock before this work starts.
"""

from __future__ import annotations

import numpy as np

from api.db import Recording
from api.errors import Unprocessable
from api.storage import ArtifactStore
from core.downsample import view_samples
from core.suggestions import suggest_events

from .schemas import SamplesOut, SuggestionOut, SuggestionsOut


def recording_array(store: ArtifactStore, row: Recording) -> np.ndarray:
    """The recording's T × C array, memory-mapped (read-only) from the store."""
    return np.load(store.path_of(row.array_sha256), mmap_mode="r", allow_pickle=False)


def channel_positions(row: Recording, channels: str | None) -> list[int]:
    """Column positions of a comma-separated channel list (all channels if ``None``)."""
    if not channels:
        return list(range(len(row.channels)))
    names = [c.strip() for c in channels.split(",") if c.strip()]
    unknown = [c for c in names if c not in row.channels]
    if unknown or not names:
        raise Unprocessable(f"unknown channels {unknown}; the recording has {row.channels}",
                            field="channels")
    return [row.channels.index(c) for c in names]


def samples(store: ArtifactStore, row: Recording, *, start: int, stop: int | None,
            max_points: int, channels: str | None) -> SamplesOut:
    """``[start, stop)`` of the chosen channels in at most ``max_points`` points."""
    stop = row.n_samples if stop is None else stop
    if not 0 <= start < stop <= row.n_samples:
        raise Unprocessable(f"range start={start}, stop={stop} is not within "
                            f"0..{row.n_samples}", field="start")
    positions = channel_positions(row, channels)
    view = view_samples(recording_array(store, row), start, stop, max_points, positions)
    return SamplesOut(recording_id=row.id, start=view.start, stop=view.stop,
                      n_samples=row.n_samples, sample_rate_hz=row.sample_rate_hz,
                      mode=view.mode, channels=[row.channels[p] for p in positions],
                      x=view.x.tolist(), values=view.values.tolist())


def suggestions(store: ArtifactStore, row: Recording, *, label: str,
                limit: int) -> SuggestionsOut:
    """Suggested events of ``label`` (change points, ``core.suggestions``), strongest
    first, leaving out those within 2 samples of an event of that label already there."""
    taken = tuple(e["index"] for e in row.events if e["label"] == label)
    separation = max(1, round(0.1 * row.sample_rate_hz))  # two events ≥ 0.1 s apart
    found = suggest_events(recording_array(store, row), limit=limit,
                           min_separation=separation, exclude=taken)
    return SuggestionsOut(recording_id=row.id, label=label, suggestions=[
        SuggestionOut(index=s.index, t=s.index / row.sample_rate_hz, strength=s.strength,
                      rank=s.rank) for s in found])
