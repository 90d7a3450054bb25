"""``transient evaluate``: replay a bundle over a folder-format dataset, offline.

The stream replay of SPEC §3 with the bundle's own trigger and the label, tolerance and
maximum delay its job replayed with: per recording the hits, misses, false alarms, delays
and detection samples, and the totals. On the job's own test groups (``--group``) the totals
equal the job result's ``selected.test.stream``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rich.console import Console
from rich.table import Table


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("evaluate", help="replay a detector bundle over a folder dataset",
                            description=__doc__.splitlines()[0])
    p.add_argument("bundle", type=Path, help="the bundle (zip)")
    p.add_argument("directory", type=Path, help="dataset in the folder format (labels.json)")
    p.add_argument("--group", action="append", default=[], metavar="GROUP",
                   help="evaluate only this group's recordings (repeatable; default: all)")
    p.add_argument("--json", type=Path, metavar="FILE", help="write the evaluation here")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from core.detection import evaluate_bundle, select_groups
    from core.recordings import RecordingError, load_folder

    from . import UserError, open_bundle

    detector, manifest = open_bundle(args.bundle)
    try:
        recordings = select_groups(load_folder(args.directory).recordings, args.group)
        result = evaluate_bundle(detector, manifest, recordings)
    except (RecordingError, ValueError) as exc:
        raise UserError(str(exc)) from None
    model = manifest.get("model", {})
    result = {"model": model.get("name"), "version": model.get("version"), **result}
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    _print(result, Console())
    return 0


def _ms(value: float | None) -> str:
    return "–" if value is None else f"{value:.0f}"


def _print(result: dict, console: Console) -> None:
    table = Table(title=f"stream replay of {result['label']!r}")
    for column in ("recording", "group", "events", "hits", "misses", "false alarms",
                   "delays (ms)", "detections"):
        table.add_column(column)
    for r in result["recordings"]:
        table.add_row(r["name"], r["group"], str(r["events"]), str(r["hits"]),
                      str(r["misses"]), str(r["false_alarms"]),
                      " ".join(_ms(d) for d in r["delays_ms"]),
                      " ".join(str(s) for s in r["detections"]))
    console.print(table)
    t = result["totals"]
    console.print(f"{t['recordings']} recordings: {t['hits']} hits, {t['misses']} misses, "
                  f"{t['false_alarms']} false alarms; delay median {_ms(t['delay_ms_median'])}"
                  f" ms, max {_ms(t['delay_ms_max'])} ms", highlight=False)
