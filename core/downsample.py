"""Samples of a recording for a viewer: every sample of a short range, or the min and max
of each screen bucket of a long one, so that a plot a few thousand pixels wide draws the
same envelope as the full signal (no transient falls between two drawn points)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Samples:
    """``x`` (sample indices, ascending) and ``values`` (C × len(x)) of ``[start, stop)``;
    ``mode`` is ``"full"`` (every sample) or ``"minmax"`` (two points per bucket)."""

    start: int
    stop: int
    mode: str
    x: np.ndarray
    values: np.ndarray


def view_samples(data: np.ndarray, start: int, stop: int, max_points: int,
                 columns: list[int] | None = None) -> Samples:
    """The samples of ``data[start:stop]`` (T × C; only ``columns`` if given) in at most
    ``max_points`` points.

    A range of at most ``max_points`` samples comes whole; a longer one is cut into
    ``max_points // 2`` buckets of (nearly) equal length, each giving its minimum at the
    bucket's first index and its maximum at its middle index, per channel.
    """
    if not 0 <= start < stop <= data.shape[0]:
        raise ValueError(f"range {start}..{stop} is not within 0..{data.shape[0]}")
    if max_points < 2:
        raise ValueError("max_points must be at least 2")
    n = stop - start
    block = np.asarray(data[start:stop], dtype=np.float64)  # only this range is read
    if columns is not None:
        block = block[:, columns]
    if n <= max_points:
        return Samples(start, stop, "full", np.arange(start, stop), block.T)
    buckets = max_points // 2
    edges = start + (np.arange(buckets + 1) * n) // buckets
    offsets = edges[:-1] - start
    low = np.minimum.reduceat(block, offsets, axis=0)
    high = np.maximum.reduceat(block, offsets, axis=0)
    x = np.empty(2 * buckets, dtype=np.int64)
    x[0::2] = edges[:-1]
    x[1::2] = (edges[:-1] + edges[1:]) // 2
    values = np.empty((block.shape[1], 2 * buckets))
    values[:, 0::2] = low.T
    values[:, 1::2] = high.T
    return Samples(start, stop, "minmax", x, values)
