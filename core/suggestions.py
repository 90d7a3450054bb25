"""Suggested events: where a recording's signal changes abruptly (change points).

A transient (S Fig. 2, K Fig. 3) is a sudden change of the force/torque *rate*: the
derivative jumps while the signal itself may hardly move. So the suggestions come from the
first difference ``d[k] = x[k+1] − x[k]`` of every channel:

1. each channel's difference is standardised robustly, ``z = (d − median d) / (1.4826 · MAD
   d)``, estimated on at most ``SCALE_SAMPLES`` evenly spaced differences (a channel that
   never changes contributes nothing), so channels of any unit weigh
   alike and the quiet stretches of a guarded motion have |z| ≈ 1;
2. the strength of a change at ``k`` is the Euclidean norm of ``z[k]`` over the channels;
   its peaks (``scipy.signal.find_peaks``, at least ``min_separation`` apart) are the
   candidate events, strongest first;
3. each peak is placed at its onset: in the ``back`` differences before the peak, the split
   of ``z`` into two segments of constant mean per channel with the least squared error
   (one least-squares change point in the mean of the derivative); the suggested index is
   the first sample after the split — the first sample the transient moved.

Pure numpy/scipy; the API route ``GET /v1/recordings/{id}/suggestions`` calls
:func:`suggest_events`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import find_peaks

#: robust scale of a normal distribution from its median absolute deviation
MAD_TO_SD = 1.4826
MAX_SUGGESTIONS = 100
SCALE_SAMPLES = 100_000


@dataclass(frozen=True)
class Suggestion:
    """A suggested event at sample ``index``; ``strength`` is the peak's norm of the
    standardised derivative (≈ 1 on quiet signal), ``rank`` 1 is the strongest."""

    index: int
    strength: float
    rank: int


def change_strength(data: np.ndarray) -> np.ndarray:
    """The standardised derivative ``z`` (T−1 × C) of a T × C recording (step 1)."""
    diff = np.diff(np.asarray(data, dtype=np.float64), axis=0)
    # the scale of quiet signal needs no more than SCALE_SAMPLES evenly spaced differences
    stride = max(1, diff.shape[0] // SCALE_SAMPLES)
    columns = np.ascontiguousarray(diff[::stride].T)  # medians along contiguous rows
    centre = np.median(columns, axis=1)
    scale = np.median(np.abs(columns - centre[:, None]), axis=1) * MAD_TO_SD
    spread = columns.std(axis=1)
    # a channel whose differences are mostly constant (MAD 0) still counts by its sd
    scale = np.where(scale > 0, scale, spread)
    z = np.zeros_like(diff)
    live = scale > 0
    z[:, live] = (diff[:, live] - centre[live]) / scale[live]
    return z


def onset(z: np.ndarray, peak: int, back: int) -> int:
    """The first difference of the change that peaks at ``peak`` (step 3): the split of
    ``z[peak−back … peak]`` into two constant-mean segments with the least squared error."""
    lo = max(0, peak - back)
    segment = z[lo:peak + 1]
    n = segment.shape[0]
    if n < 2:
        return peak
    # prefix sums give every split's squared error in O(n·C)
    s1 = np.cumsum(segment, axis=0)
    s2 = np.cumsum(segment ** 2, axis=0)
    total1, total2 = s1[-1], s2[-1]
    k = np.arange(1, n)[:, None]
    left = s2[:-1] - s1[:-1] ** 2 / k
    right = (total2 - s2[:-1]) - (total1 - s1[:-1]) ** 2 / (n - k)
    cost = (left + right).sum(axis=1)
    return lo + int(np.argmin(cost)) + 1


def suggest_events(data: np.ndarray, *, limit: int = 10, min_separation: int = 25,
                   back: int = 10, exclude: tuple[int, ...] = (),
                   exclude_radius: int = 2) -> list[Suggestion]:
    """Up to ``limit`` suggested event indices of a T × C recording, strongest first.

    ``min_separation`` (samples) keeps two suggestions apart; ``exclude`` lists indices
    already labelled: a suggestion within ``exclude_radius`` of one is dropped.
    """
    data = np.asarray(data)
    if data.ndim != 2:
        raise ValueError(f"expected a T × C array, got shape {data.shape}")
    if not 1 <= limit <= MAX_SUGGESTIONS:
        raise ValueError(f"limit must be in 1..{MAX_SUGGESTIONS}, got {limit}")
    if data.shape[0] < 3:
        return []
    z = change_strength(data)
    strength = np.sqrt((z ** 2).sum(axis=1))
    peaks, _ = find_peaks(strength, distance=max(1, min_separation))
    if peaks.size == 0:
        peaks = np.array([int(np.argmax(strength))])
    order = peaks[np.argsort(-strength[peaks], kind="stable")]
    taken = np.asarray(exclude, dtype=np.int64)
    found: list[Suggestion] = []
    for peak in order:
        index = onset(z, int(peak), back) + 1  # difference k moves sample k+1
        if taken.size and np.min(np.abs(taken - index)) <= exclude_radius:
            continue
        found.append(Suggestion(index, float(strength[peak]), len(found) + 1))
        if len(found) == limit:
            break
    return found
