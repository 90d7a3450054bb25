"""Terminal rendering of a detector's result (the SPEC §5 ``selected`` record) with rich."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table


def _ms(value: float | None) -> str:
    return "—" if value is None else f"{value:.1f} ms"


def selected_table(selected: dict) -> Table:
    """One table: the detector, its validation and test metrics and stream replays, the
    threshold baseline."""
    table = Table(title="Selected detector", show_header=False, title_justify="left")
    table.add_column("what", style="bold")
    table.add_column("value")
    params = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                       for k, v in selected.get("params", {}).items())
    table.add_row("kind", selected["kind"] + (f" (initial {selected['initial']})"
                                              if selected.get("initial") else ""))
    table.add_row("channels", ", ".join(selected["channels"]))
    table.add_row("npre / npost", f"{selected['npre']} / {selected['npost']}")
    table.add_row("parameters", params or "—")
    if selected.get("seed") is not None:
        table.add_row("training seed", str(selected["seed"]))
    parts = [("validation", selected["validation"]), ("test", selected.get("test"))]
    for part, figures in parts:
        if not figures:
            table.add_row(f"{part}", "no test set (too few groups): validation figures only")
            continue
        w, s = figures["window"], figures["stream"]
        table.add_row(
            f"{part} windows",
            f"fp {w['fp']}  fn {w['fn']}  cost {w['cost']:g}  precision {w['precision']:.3f}  "
            f"recall {w['recall']:.3f}  F1 {w['f1']:.3f}",
        )
        table.add_row(
            f"{part} stream replay",
            f"{s['recordings']} recordings: {s['hits']} hits, {s['false_alarms']} false "
            f"alarms, {s['misses']} misses; delay median {_ms(s['delay_ms_median'])}, "
            f"max {_ms(s['delay_ms_max'])}",
        )
    b = selected.get("threshold_baseline")
    if b:
        table.add_row(
            "threshold baseline",
            f"{b['channel']} {b['direction']} {b['threshold']:.4g}: {b['hits']} hits, "
            f"{b['false_alarms']} false alarms, {b['misses']} misses; delay median "
            f"{_ms(b['delay_ms_median'])}",
        )
        table.add_row("saved against threshold", _ms(b["saved_ms_median"]) + " (median)")
    else:
        table.add_row("threshold baseline", "no single-channel threshold detects the events")
    return table


def print_selected(selected: dict, console: Console | None = None) -> None:
    (console or Console()).print(selected_table(selected))
