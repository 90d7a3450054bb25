"""Helpers shared by the report's figures and tables: stage lookup, grouping, figures."""

from __future__ import annotations

import base64
import io
import re
from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from typing import Any

from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.text import Text
from PIL import Image

DPI = 90
INITIAL_ORDER = ("ls", "boost", "ls+boost")
INITIAL_NAMES = {
    "ls": "Least squares",
    "boost": "Boosting",
    "ls+boost": "Least squares + boosting",
}
KIND_NAMES = {
    "ls": "Least squares",
    "boost": "AdaBoost",
    "primal_svm": "Primal SVM",
    "dual_svm": "Dual SVM",
    "rnn": "Elman RNN",
}

Row = Mapping[str, Any]


def stage(result: Mapping[str, Any], name: str) -> Mapping[str, Any] | None:
    """The stage called ``name`` of a job result, or None when it did not run."""
    for entry in result.get("stages") or ():
        if isinstance(entry, Mapping) and entry.get("name") == name:
            return entry
    return None


def stage_rows(result: Mapping[str, Any], name: str) -> list[Row]:
    """The rows of stage ``name`` (empty when the stage is absent)."""
    found = stage(result, name)
    return [r for r in (found or {}).get("rows") or () if isinstance(r, Mapping)]


def initial_name(initial: Any) -> str:
    """A readable name of an initial training (S III-F-1)."""
    return INITIAL_NAMES.get(str(initial), str(initial))


def kind_name(kind: Any) -> str:
    return KIND_NAMES.get(str(kind), str(kind))


def initials_of(*row_lists: Iterable[Row]) -> list[str]:
    """The initial trainings present, in S's order (ls, boost, ls+boost), then any others."""
    seen: list[str] = []
    for rows in row_lists:
        for row in rows:
            initial = str(row.get("initial"))
            if initial not in seen:
                seen.append(initial)
    order = {name: k for k, name in enumerate(INITIAL_ORDER)}
    return sorted(seen, key=lambda name: (order.get(name, len(order)), seen.index(name)))


def channels_of(row: Row) -> tuple[str, ...]:
    return tuple(str(c) for c in row.get("channels") or ())


def group_rows(rows: Iterable[Row], key: Callable[[Row], Hashable]) -> dict[Hashable, list[Row]]:
    """Rows grouped by ``key``, groups in order of first appearance."""
    groups: dict[Hashable, list[Row]] = {}
    for row in rows:
        groups.setdefault(key(row), []).append(row)
    return groups


def as_float(value: Any) -> float | None:
    """``value`` as a float, None when it is missing or not a number."""
    if isinstance(value, bool) or value is None:
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def best_rows(rows: Sequence[Row], key: Callable[[Row], Hashable], score: str) -> list[Row]:
    """The rows flagged ``best`` by the stage's reducer; when no row carries the flag, the
    lowest ``score`` of each ``key`` group (a result written without the flags)."""
    if any("best" in row for row in rows):
        return [row for row in rows if row.get("best")]
    chosen = []
    for group in group_rows(rows, key).values():
        scored = [r for r in group if as_float(r.get(score)) is not None]
        if scored:
            chosen.append(min(scored, key=lambda r: as_float(r.get(score))))
    return chosen


_UNESCAPED_DOLLAR = re.compile(r"(?<!\\)\$")


def mpl_text(value: Any) -> str:
    """User text safe for matplotlib: a ``$`` would otherwise start mathtext (and a broken
    formula in a channel name would make the whole report fail to render). Idempotent."""
    return _UNESCAPED_DOLLAR.sub(r"\\$", str(value))


def escape_figure_text(fig: Figure) -> None:
    """Escape every ``$`` in the figure's texts, including those set by shared plots."""
    for text in fig.findobj(Text):
        raw = text.get_text()
        if "$" in raw:
            text.set_text(mpl_text(raw))


def channel_list(channels: Sequence[str], limit: int = 48) -> str:
    """Channel names joined for a plot label, shortened past ``limit`` characters."""
    text = ", ".join(channels)
    return mpl_text(text if len(text) <= limit else text[: limit - 1] + "…")


def new_figure(width: float, height: float) -> Figure:
    """An Agg figure with constrained layout, outside pyplot's global state."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def figure_png(fig: Figure, dpi: int = DPI) -> bytes:
    """The figure as compact PNG bytes (user text escaped); the figure is cleared after."""
    buffer = io.BytesIO()
    try:
        escape_figure_text(fig)
        fig.savefig(buffer, format="png", dpi=dpi)
    finally:
        fig.clear()
    return palette_png(buffer.getvalue())


def png_data_uri(fig: Figure, dpi: int = DPI) -> str:
    """The figure as a ``data:image/png;base64,…`` URI; the figure is cleared afterwards."""
    return "data:image/png;base64," + base64.b64encode(figure_png(fig, dpi)).decode()


def palette_png(png: bytes, colours: int = 256) -> bytes:
    """The PNG reduced to a palette of ``colours`` (a third of the size for line plots, no
    visible difference at report resolution); the original when that is not smaller."""
    with Image.open(io.BytesIO(png)) as image:
        reduced = image.convert("RGB").quantize(colours)
    buffer = io.BytesIO()
    reduced.save(buffer, format="PNG")
    return buffer.getvalue() if buffer.tell() < len(png) else png


def colours(n: int) -> list:
    """``n`` distinguishable colours (tab10, tab20 past ten)."""
    cmap = colormaps["tab20" if n > 10 else "tab10"]
    return [cmap(k % cmap.N) for k in range(n)]
