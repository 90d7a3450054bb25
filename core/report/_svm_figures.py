"""The SVM grid of S III-F-4: primal cost against P, dual cost over (P, l) as a heat map."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from ._common import Row, as_float, channel_list, channels_of, group_rows, initial_name, new_figure

MAX_CONFIGURATIONS = 4  # SVM grids drawn; the others are summarised in S Table II


def svm_config_key(row: Row) -> tuple:
    """The configuration an SVM grid point belongs to: initial, channels, npre, npost."""
    return (str(row.get("initial")), channels_of(row), row.get("npre"), row.get("npost"))


def _cost(row: Row) -> float:
    value = as_float(row.get("cost"))
    return np.inf if value is None else value


def best_configurations(rows: Sequence[Row], limit: int = MAX_CONFIGURATIONS) -> list[list[Row]]:
    """The grid points of the ``limit`` configurations with the lowest cost of any point
    (ties: fewer channels, then the order of the result)."""
    groups = list(group_rows(rows, svm_config_key).values())
    ranked = sorted(range(len(groups)), key=lambda k: (
        min(_cost(r) for r in groups[k]), len(channels_of(groups[k][0])), k))
    return [groups[k] for k in ranked[:limit]]


def _best(rows: Sequence[Row]) -> Row | None:
    flagged = [r for r in rows if r.get("best")]
    scored = flagged or [r for r in rows if np.isfinite(_cost(r))]
    return min(scored, key=_cost) if scored else None


def _primal_panel(ax: Axes, rows: Sequence[Row]) -> None:
    rows = sorted((r for r in rows if as_float(r.get("P")) is not None), key=lambda r: r["P"])
    ax.plot([r["P"] for r in rows], [_cost(r) for r in rows], color="grey", lw=0.8)
    for grid, style in (("coarse", {"marker": "o", "color": "#1f77b4", "ms": 6}),
                        ("refined", {"marker": "s", "color": "#ff7f0e", "ms": 4})):
        points = [r for r in rows if r.get("grid", "coarse") == grid]
        if points:
            ax.plot([r["P"] for r in points], [_cost(r) for r in points], lw=0,
                    label=f"{grid} grid", **style)
    best = _best(rows)
    title = "Primal SVM (S eq. 6)"
    if best is not None:
        ax.plot([best["P"]], [_cost(best)], marker="*", ms=15, color="#d62728", mec="k",
                lw=0, label="best", zorder=3)
        title += f": best P = {best['P']:.3g}, J = {_cost(best):.3g}"
    ax.set_xscale("log")
    ax.set_xlabel("P (penalty)")
    ax.set_ylabel("mean validation cost")
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax.legend(fontsize=8)


def log_edges(values: Sequence[float]) -> np.ndarray:
    """Cell edges around sorted positive grid values, at geometric midpoints."""
    v = np.log10(np.asarray(values, dtype=float))
    if v.size == 1:
        return 10.0 ** np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return 10.0 ** np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def _dual_panel(fig: Figure, ax: Axes, rows: Sequence[Row]) -> None:
    rows = [r for r in rows if (as_float(r.get("P")) or 0) > 0
            and (as_float(r.get("length_scale")) or 0) > 0]
    if not rows:
        ax.set_axis_off()
        return
    costs = np.array([_cost(r) for r in rows])
    finite = costs[np.isfinite(costs)]
    lo, hi = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
    norm = Normalize(lo - 0.5, hi + 0.5) if hi == lo else Normalize(lo, hi)
    cmap = "viridis_r"
    coarse = [r for r in rows if r.get("grid", "coarse") == "coarse"]
    if coarse:
        ps = sorted({float(r["P"]) for r in coarse})
        ls = sorted({float(r["length_scale"]) for r in coarse})
        grid = np.full((len(ls), len(ps)), np.nan)
        for r in coarse:
            grid[ls.index(float(r["length_scale"])), ps.index(float(r["P"]))] = _cost(r)
        mesh = ax.pcolormesh(log_edges(ps), log_edges(ls), np.ma.masked_invalid(grid),
                             cmap=cmap, norm=norm, edgecolors="white", linewidth=0.4)
        ax.scatter([r["P"] for r in coarse], [r["length_scale"] for r in coarse], s=5,
                   color="k", label="coarse grid")
    refined = [r for r in rows if r.get("grid") == "refined"]
    if refined:
        mesh = ax.scatter([r["P"] for r in refined], [r["length_scale"] for r in refined],
                          c=[_cost(r) for r in refined], cmap=cmap, norm=norm, s=42,
                          edgecolors="k", linewidths=0.6, label="refined grid", zorder=2)
    best = _best(rows)
    title = "Dual SVM (S eqs. 7–9)"
    if best is not None:
        ax.scatter([best["P"]], [best["length_scale"]], marker="*", s=220, color="#d62728",
                   edgecolors="k", linewidths=0.6, label="best", zorder=3)
        title += (f": best P = {best['P']:.3g}, l = {best['length_scale']:.3g}, "
                  f"J = {_cost(best):.3g}")
    fig.colorbar(mesh, ax=ax, label="mean validation cost (lower is better)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("P (penalty)")
    ax.set_ylabel("l (kernel length scale)")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=3,
              frameon=False)


def svm_figure(rows: Sequence[Row]) -> Figure | None:
    """One configuration's SVM grid (S III-F-4, S Table II): primal cost against P on a
    log axis, and the dual cost over (P, l) as a log–log heat map of the coarse grid with
    the refined points drawn on it; the best point of each starred."""
    primal = [r for r in rows if r.get("kind") == "primal_svm"]
    dual = [r for r in rows if r.get("kind") == "dual_svm"]
    panels = [p for p in (primal, dual) if p]
    if not panels:
        return None
    fig = new_figure(5.6 * len(panels) + 0.6, 3.9)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    k = 0
    if primal:
        _primal_panel(axes[k], primal)
        k += 1
    if dual:
        _dual_panel(fig, axes[k], dual)
    initial, channels, npre, npost = svm_config_key(rows[0])
    fig.suptitle(f"SVM grid · {initial_name(initial)} initial training · {len(channels)} ch: "
                 f"{channel_list(channels)} · npre = {npre}, npost = {npost}", fontsize=11)
    return fig
