"""Figures shared by the examples and the reports (matplotlib Agg, no pyplot state)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .recordings import Dataset


def channel_unit(name: str) -> str:
    """The unit of a channel by its name: forces in N, torques (T…, tau…) in N·m."""
    lowered = name.lower()
    if lowered.startswith("f"):
        return "N"
    if lowered.startswith(("t", "tau", "m")):
        return "N·m"
    return ""


def aligned_figure(
    dataset: Dataset,
    label: str,
    *,
    before_s: float | None = None,
    after_s: float | None = None,
    title: str | None = None,
) -> Figure:
    """All recordings of ``dataset`` shifted so that their ``label`` event is at t = 0 (S Fig. 2).

    One subplot per channel, one colour per group; every event of the label is drawn (a
    recording with several events contributes one trace per event). ``before_s`` and
    ``after_s`` clip the time axis (default: everything recorded).
    """
    rate = dataset.sample_rate_hz
    channels = dataset.channels
    groups = dataset.groups
    ncols = 2 if len(channels) > 3 else 1
    nrows = int(np.ceil(len(channels) / ncols))
    fig = Figure(figsize=(5.2 * ncols, 1.9 * nrows + 0.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, sharex=True, squeeze=False).ravel()
    colours = _group_colours(len(groups))
    lo, hi = np.inf, -np.inf
    for rec in dataset:
        colour = colours[groups.index(rec.group)]
        t_all = np.arange(rec.n_samples) / rate
        for index in rec.event_indices(label):
            t = t_all - index / rate
            keep = np.ones_like(t, dtype=bool)
            if before_s is not None:
                keep &= t >= -before_s
            if after_s is not None:
                keep &= t <= after_s
            lo, hi = min(lo, t[keep][0]), max(hi, t[keep][-1])
            for c, ax in enumerate(axes[: len(channels)]):
                ax.plot(t[keep], rec.data[keep, c], color=colour, lw=0.6, alpha=0.8)
    for c, ax in enumerate(axes[: len(channels)]):
        unit = channel_unit(channels[c])
        ax.set_ylabel(f"{channels[c]} [{unit}]" if unit else channels[c])
        ax.axvline(0.0, color="k", lw=0.6, ls="--")
        ax.grid(True, lw=0.3, alpha=0.5)
        if np.isfinite(lo):
            ax.set_xlim(lo, hi)
    for ax in axes[len(channels):]:
        ax.set_visible(False)
    for ax in axes[max(len(channels) - ncols, 0): len(channels)]:
        ax.set_xlabel(f"time from the {label} event [s]")
        ax.xaxis.set_tick_params(labelbottom=True)
    fig.suptitle(title or f"{dataset.name}: {len(dataset)} recordings aligned at '{label}'")
    return fig


def plot_aligned(dataset: Dataset, label: str, path: str | Path, *, dpi: int = 100,
                 **options) -> Path:
    """Save :func:`aligned_figure` (``options`` are its keywords) to ``path``; the format
    follows the suffix (PNG, SVG, PDF)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    aligned_figure(dataset, label, **options).savefig(path, dpi=dpi)
    return path


def _group_colours(n: int) -> list:
    cmap = colormaps["tab20" if n > 10 else "tab10"]
    return [cmap(k % cmap.N) for k in range(n)]


def recording_figure(data: np.ndarray, channels, sample_rate_hz: float, events,
                     title: str = "", *, max_points: int = 2000,
                     max_channels: int = 24) -> Figure:
    """One recording: a panel per channel over time, every event a labelled vertical line.

    ``events`` are ``(label, index)`` pairs. The figure is 9 inches (900 px at 100 dpi)
    wide, so each channel is drawn from at most ``max_points`` points: the minimum and
    maximum of each screen bucket (:func:`core.downsample.view_samples`), the envelope the
    full signal would draw, at a cost that does not grow with the recording's length. At
    most ``max_channels`` panels are drawn (the title says how many were left out), and the
    events of one label are one line collection per panel, so neither thousands of channels
    nor thousands of events make the rendering slow.
    """
    from .downsample import view_samples

    shown = list(channels)[:max_channels]
    n = len(shown)
    fig = Figure(figsize=(9, 1.3 + 1.2 * n), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    view = view_samples(data, 0, data.shape[0], max_points, list(range(n)))
    t = view.x / sample_rate_hz
    labels = sorted({label for label, _ in events})
    colour = dict(zip(labels, colormaps["tab10"].colors, strict=False))
    times = {label: np.array([i for lab, i in events if lab == label]) / sample_rate_hz
             for label in labels}
    for k, (ax, name) in enumerate(zip(axes, shown, strict=True)):
        ax.plot(t, view.values[k], lw=0.8, color="0.2")
        unit = channel_unit(name)
        ax.set_ylabel(f"{name} [{unit}]" if unit else name)
        ax.grid(alpha=0.3)
        for label in labels:
            ax.vlines(times[label], 0, 1, transform=ax.get_xaxis_transform(),
                      colors=[colour[label]], lw=1.2, linestyles="--",
                      label=label if k == 0 else None)
    if labels:
        axes[0].legend(loc="upper left", fontsize="small", title="events")
    axes[-1].set_xlabel("time [s]")
    hidden = len(channels) - n
    if hidden:
        title = f"{title} · first {n} of {len(channels)} channels" if title else (
            f"first {n} of {len(channels)} channels")
    if title:
        fig.suptitle(title)
    return fig
