"""Selection rules shared by the reducers: best with deterministic ties, refined grids."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import TypeVar

import numpy as np

T = TypeVar("T")


def best(items: Iterable[T], score: Callable[[T], float], tie: Callable[[T], tuple]) -> T:
    """The item with the lowest score; equal scores (to 1e-12) go to the smallest ``tie``."""
    pool = list(items)
    if not pool:
        raise ValueError("nothing to choose from")
    low = min(score(i) for i in pool)
    return min((i for i in pool if score(i) <= low + 1e-12), key=tie)


def refined_grid(coarse: Sequence[float], chosen: float, points: int) -> tuple[float, ...]:
    """``points`` log-spaced values around ``chosen``, half a coarse step to either side
    (S III-F-4: "refining the grid around the best grid points").

    The coarse step is the ratio between neighbouring coarse values (a factor 10 when the
    coarse grid has a single value). Values are rounded to 6 significant digits so that
    they are readable and identical on every machine.
    """
    grid = sorted(coarse)
    i = grid.index(chosen)
    below = grid[i] / grid[i - 1] if i > 0 else None
    above = grid[i + 1] / grid[i] if i + 1 < len(grid) else None
    step_down = below or above or 10.0
    step_up = above or below or 10.0
    if points == 1:
        return (float(chosen),)
    values = np.geomspace(chosen / np.sqrt(step_down), chosen * np.sqrt(step_up), points)
    return tuple(float(f"{v:.6g}") for v in values)
