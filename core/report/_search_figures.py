"""Figures of the staged search (S Figs. 3–4) and the RNN window search (K Sec. II-C)."""

from __future__ import annotations

import zlib
from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ._common import (
    Row,
    as_float,
    best_rows,
    channel_list,
    channels_of,
    colours,
    group_rows,
    initial_name,
    initials_of,
    new_figure,
)

JITTER = 0.18  # half-width of the channel-subset markers' horizontal perturbation (S Fig. 3)


def subset_jitter(channels: Sequence[str]) -> float:
    """A small deterministic horizontal offset of a subset's marker, from its channel names
    (S Fig. 3 perturbs every marker so that equal results stay visible)."""
    digest = zlib.crc32("\x1f".join(channels).encode("utf-8"))
    return (digest / 0xFFFFFFFF - 0.5) * 2 * JITTER


def _subset_key(row: Row) -> tuple:
    return (str(row.get("initial")), int(row.get("n_channels") or len(channels_of(row))))


def channels_figure(rows: Sequence[Row]) -> Figure | None:
    """S Fig. 3: mean validation cost of every channel subset against its number of
    channels, one panel per initial training, the best subset of each size highlighted."""
    rows = [r for r in rows if as_float(r.get("cost")) is not None]
    if not rows:
        return None
    initials = initials_of(rows)
    best = {id(r) for r in best_rows(rows, _subset_key, "cost")}
    fig = new_figure(4.0 * len(initials) + 0.6, 3.9)
    axes = fig.subplots(1, len(initials), sharey=True, squeeze=False)[0]
    sizes = sorted({_subset_key(r)[1] for r in rows})
    for ax, initial in zip(axes, initials, strict=True):
        mine = [r for r in rows if str(r.get("initial")) == initial]
        x = [_subset_key(r)[1] + subset_jitter(channels_of(r)) for r in mine]
        ax.scatter(x, [float(r["cost"]) for r in mine], s=14, color="#4a78b5", alpha=0.55,
                   linewidths=0, label="channel subset")
        top = [r for r in mine if id(r) in best]
        ax.scatter([_subset_key(r)[1] + subset_jitter(channels_of(r)) for r in top],
                   [float(r["cost"]) for r in top], s=110, marker="*", color="#d62728",
                   edgecolors="k", linewidths=0.5, zorder=3, label="best of its size")
        for r in top:
            ax.annotate(channel_list(channels_of(r), 24),
                        (_subset_key(r)[1] + subset_jitter(channels_of(r)), float(r["cost"])),
                        xytext=(5, 5), textcoords="offset points", fontsize=7,
                        bbox={"boxstyle": "round,pad=0.15", "fc": "white", "alpha": 0.75,
                              "lw": 0})
        ax.set_xticks(sizes)
        ax.set_xlim(min(sizes) - 0.5, max(sizes) + 0.5)
        ax.set_title(f"{initial_name(initial)} initial training", fontsize=10)
        ax.set_xlabel("number of channels")
        ax.grid(True, lw=0.3, alpha=0.5)
    axes[0].set_ylabel("mean validation cost J (S eq. 1)")
    axes[0].legend(fontsize=8, loc="upper right")
    npre = rows[0].get("npre")
    fig.suptitle(f"Channel subsets (S Fig. 3), npre = npost = {npre}; markers jittered "
                 "horizontally", fontsize=11)
    return fig


def _config_key(row: Row) -> tuple:
    return (str(row.get("initial")), channels_of(row))


def _sweep_panel(ax: Axes, rows: Sequence[Row], x_name: str, penalised: str) -> list:
    """One S Fig. 4 panel: J (×) and its penalised measure (○) per configuration; the
    chosen value filled. Returns legend handles of the configurations."""
    configs = group_rows(rows, _config_key)
    order = sorted(configs, key=lambda key: (len(key[1]), key[1]))
    handles = []
    for colour, key in zip(colours(len(order)), order, strict=True):
        group = sorted(configs[key], key=lambda r: int(r.get(x_name) or 0))
        x = [int(r.get(x_name) or 0) for r in group]
        ax.plot(x, [as_float(r.get("cost")) for r in group], color=colour, marker="x", ms=4,
                lw=0.7)
        pen = [as_float(r.get(penalised)) for r in group]
        if any(v is not None for v in pen):
            ax.plot(x, [np.nan if v is None else v for v in pen], color=colour, marker="o",
                    ms=4, mfc="none", lw=0.7, ls="--")
        for r in best_rows(group, lambda _r: 0, penalised):
            value = as_float(r.get(penalised))
            if value is None:
                value = as_float(r.get("cost"))
            ax.plot([int(r.get(x_name) or 0)], [value], marker="o", ms=9, color=colour,
                    mec="k", zorder=3)
        handles.append(Line2D([], [], color=colour, lw=2,
                              label=f"{len(key[1])} ch: {channel_list(key[1], 30)}"))
    ax.set_xlabel(f"{x_name} [samples]")
    ax.grid(True, lw=0.3, alpha=0.5)
    return handles


def windows_figure(npost_rows: Sequence[Row], npre_rows: Sequence[Row]) -> Figure | None:
    """S Fig. 4: cost J and J1 = J + p1·npost² against npost (left), J and J2 = J + p2·npre
    against npre (right); one row per initial training, one colour per configuration."""
    sweeps = [(r, x, p) for r, x, p in ((npost_rows, "npost", "j1"), (npre_rows, "npre", "j2"))
              if r]
    if not sweeps:
        return None
    initials = initials_of(*(rows for rows, _, _ in sweeps))
    fig = new_figure(5.2 * len(sweeps) + 2.6, 2.9 * len(initials) + 0.5)
    axes = fig.subplots(len(initials), len(sweeps), squeeze=False)
    for i, initial in enumerate(initials):
        handles: list = []
        for j, (rows, x_name, penalised) in enumerate(sweeps):
            ax = axes[i, j]
            mine = [r for r in rows if str(r.get("initial")) == initial]
            handles = _sweep_panel(ax, mine, x_name, penalised) or handles
            ax.set_title(f"{initial_name(initial)}: J and {penalised.upper()} against {x_name}",
                         fontsize=10)
            ax.set_ylabel("validation cost")
        markers = [
            Line2D([], [], color="k", marker="x", lw=0.7, label="J (S eq. 1)"),
            Line2D([], [], color="k", marker="o", mfc="none", ls="--", lw=0.7,
                   label="J1 / J2 (S eq. 10)"),
            Line2D([], [], color="k", marker="o", ms=9, lw=0, label="chosen value"),
        ]
        axes[i, -1].legend(handles=handles + markers, fontsize=7.5, loc="center left",
                           bbox_to_anchor=(1.02, 0.5))
    fig.suptitle("Window sizes (S Fig. 4): J1 = J + p1·npost², J2 = J + p2·npre", fontsize=11)
    return fig


def rnn_figure(steps: Sequence[tuple[str, Row]]) -> Figure | None:
    """K Sec. II-C: precision, recall and F1 of every (npre, npost) the RNN search tried,
    in the order tried; the stages (grow, lower, final) separated by dotted lines."""
    if not steps:
        return None
    fig = new_figure(max(6.0, 0.55 * len(steps) + 2.5), 3.6)
    ax = fig.subplots()
    x = np.arange(len(steps))
    for key, name, style in (("precision", "precision P", "s-"), ("recall", "recall R", "^-"),
                             ("f1", "F1 (K eq. 7)", "o-")):
        values = [as_float(row.get(key)) for _, row in steps]
        ax.plot(x, [np.nan if v is None else v for v in values], style, ms=5, lw=1, label=name)
    for k in range(1, len(steps)):
        if steps[k][0] != steps[k - 1][0]:
            ax.axvline(k - 0.5, color="grey", lw=0.8, ls=":")
    ax.set_xticks(x, [f"{row.get('npre')},{row.get('npost')}\n{name}" for name, row in steps],
                  fontsize=7.5)
    ax.set_xlabel("npre,npost and search stage")
    ax.set_ylabel("validation metric")
    ax.set_ylim(-0.02, 1.05)
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title("RNN window search (K Sec. II-C, Table I)", fontsize=11)
    return fig
