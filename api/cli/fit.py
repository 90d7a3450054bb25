"""``transient fit``: train and evaluate ONE detector configuration on a folder dataset.

The systematic search over configurations is ``transient train``; ``fit`` is for a known
configuration (and for trying one quickly): split by group, hard-negative mining, window
metrics, stream replay and the threshold baseline on the validation groups.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rich.console import Console

KINDS = ("ls", "boost", "primal_svm", "dual_svm", "rnn")


def _param(text: str) -> tuple[str, float | int]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        number: float | int = int(value)
    except ValueError:
        try:
            number = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: {value!r} is not a number") from None
    return name, number


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser(
        "fit",
        help="train and evaluate one detector configuration",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("directory", type=Path, help="dataset in the folder format (labels.json)")
    p.add_argument("--event", required=True, help="event label to detect, e.g. snap")
    p.add_argument("--kind", choices=KINDS, default="primal_svm")
    p.add_argument("--channels", help="comma-separated channel names (default: all)")
    p.add_argument("--npre", type=int, default=10)
    p.add_argument("--npost", type=int, default=3)
    p.add_argument("--param", type=_param, action="append", default=[],
                   help="classifier parameter NAME=VALUE, e.g. P=1.0 or length_scale=50")
    p.add_argument("--cost-fp", type=float, default=1.0)
    p.add_argument("--cost-fn", type=float, default=1.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, help="write the detector bundle (zip) here")
    p.add_argument("--json", type=Path, help="write the result (SPEC §5 'selected') here")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from core.bundle import write_bundle
    from core.config import DetectorConfig, Settings
    from core.fitting import fit_detector
    from core.recordings import RecordingError, load_folder

    from . import UserError
    from .render import print_selected

    console = Console(stderr=True)
    try:
        dataset = load_folder(args.directory)
    except RecordingError as exc:
        raise UserError(str(exc)) from None
    channels = tuple(args.channels.split(",")) if args.channels else dataset.channels
    try:
        config = DetectorConfig(args.kind, channels, args.npre, args.npost, dict(args.param))
        settings = Settings(cost_fp=args.cost_fp, cost_fn=args.cost_fn)
        with console.status(f"training {args.kind} on {len(dataset)} recordings…"):
            result = fit_detector(dataset, args.event, config, settings, seed=args.seed)
    except (ValueError, TypeError) as exc:
        raise UserError(str(exc)) from None
    selected = result.selected()
    print_selected(selected, Console())
    if args.json:
        args.json.write_text(json.dumps(selected, indent=1) + "\n")
    if args.out:
        write_bundle(
            result.detector,
            args.out,
            manifest={"validation": selected["validation"], "config": config.to_dict(),
                      "settings": result.settings.to_dict()},
            test_windows=result.test_windows(),
        )
        console.print(f"bundle written to {args.out}")
    return 0
