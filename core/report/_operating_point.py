"""The operating point figure: the validation threshold curve (SPEC §3), chosen point marked."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from matplotlib.figure import Figure

from ._common import as_float, new_figure

PANELS = (("hits", "hits"), ("false_alarms_per_hour", "false alarms / h"),
          ("delay_ms_median", "median delay (ms)"))


def threshold_curve_figure(curve: Sequence[Mapping[str, Any]],
                           chosen: float | None) -> Figure | None:
    """Threshold → hits, false alarms per hour and median delay on the validation
    recordings, one panel each, the shipped ``chosen`` threshold as a vertical line."""
    points = [p for p in curve if as_float(p.get("threshold")) is not None]
    if len(points) < 2:
        return None
    fig = new_figure(7.0, 5.2)
    axes = fig.subplots(len(PANELS), 1, sharex=True)
    x = [float(p["threshold"]) for p in points]
    for ax, (key, name) in zip(axes, PANELS, strict=True):
        y = [as_float(p.get(key)) for p in points]
        ax.step(x, [float("nan") if v is None else v for v in y], where="post", color="C0")
        ax.set_ylabel(name)
        if chosen is not None:
            ax.axvline(chosen, color="C3", linestyle="--", label=f"chosen {chosen:.4g}")
    axes[0].legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("decision threshold")
    axes[0].set_title("Validation stream replay at each threshold")
    return fig
