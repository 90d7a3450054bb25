"""``transient detect``: run a bundle on one recording offline, with the bundle alone.

The recording may be any upload format (CSV, NPZ, Parquet, a ROS 2 bag with ``--topic``).
Its events come from ``--events`` or, when a ``labels.json`` beside it lists the file, from
there; with events, the stream-replay outcome (hits, false alarms, misses, delay) is
printed too. Detections are those the server's ``…/detect`` route reports.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rich.console import Console


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("detect", help="run a detector bundle on a recording",
                            description=__doc__.splitlines()[0])
    p.add_argument("bundle", type=Path, help="the bundle (zip)")
    p.add_argument("recording", type=Path, help="the recording file")
    p.add_argument("--events", help='events as JSON, e.g. [{"label": "snap", "index": 120}]')
    p.add_argument("--topic", help="the topic of a ROS 2 bag")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(handler=run)


def listed_events(path: Path) -> list[dict]:
    """The file's events from a labels.json beside it, or none."""
    labels = path.parent / "labels.json"
    try:
        entries = json.loads(labels.read_text())
    except (OSError, ValueError):
        return []
    for entry in entries if isinstance(entries, list) else []:
        if isinstance(entry, dict) and entry.get("file") == path.name:
            return list(entry.get("events") or [])
    return []


def run(args: argparse.Namespace) -> int:
    from core.detection import detect_recording
    from core.recordings import RecordingError, load_recording

    from . import UserError, open_bundle

    detector, manifest = open_bundle(args.bundle)
    try:
        events = json.loads(args.events) if args.events else listed_events(args.recording)
        recording = load_recording(args.recording, file=args.recording.name, group="detect",
                                   events=events, sample_rate_hz=detector.sample_rate_hz,
                                   topic=args.topic)
        found = detect_recording(detector, manifest, recording)
    except json.JSONDecodeError as exc:
        raise UserError(f"--events is not JSON: {exc}") from None
    except (OSError, RecordingError, ValueError) as exc:
        raise UserError(str(exc)) from None
    model = manifest.get("model", {})
    found = {"model": model.get("name"), "version": model.get("version"), **found}
    if args.json:
        print(json.dumps(found, indent=1))
        return 0
    console = Console()
    console.print(f"{detector.kind} on {', '.join(detector.channels)} "
                  f"(npre {detector.npre}, npost {detector.npost}): "
                  f"{len(found['detections'])} detection(s) in {found['samples']} samples")
    for d in found["detections"]:
        console.print(f"  sample {d['index']}  t = {d['t']:.3f} s  score {d['score']:.3f}")
    if found["stream"]:
        s = found["stream"]
        delay = s["delay_ms_median"]
        console.print(f"events: {s['hits']} hit, {s['misses']} missed, {s['false_alarms']} "
                      f"false alarm(s)" + (f"; delay {delay:.0f} ms" if delay is not None
                                           else ""))
    return 0
