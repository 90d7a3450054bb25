"""``transient simulate``: write a simulated dataset in the folder format (SPEC §2, §5)."""

from __future__ import annotations

import argparse
from pathlib import Path

from rich.console import Console


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser(
        "simulate",
        help="simulate snap or slide recordings (S) in the folder format",
        description="Simulate guarded-motion recordings (6-axis force/torque as in Stolt et "
        "al., or 7 joint torques as in Karlsson et al.) and write them in the folder format.",
    )
    p.add_argument("--motion", choices=("snap", "slide"), default="snap")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--parts", type=int, default=12, help="distinct parts (groups)")
    p.add_argument("--per-part", type=int, default=5, help="recordings per part")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--sensor",
        choices=("ft", "joints"),
        default="ft",
        help="ft: Fx..Tz at the wrist sensor; joints: 7 joint torques (noisier)",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from core.recordings import write_folder
    from core.simulation import simulate

    from . import UserError

    if args.parts < 2 or args.per_part < 1:
        raise UserError("need --parts ≥ 2 (the split is by part) and --per-part ≥ 1")
    dataset = simulate(
        args.motion, parts=args.parts, per_part=args.per_part, seed=args.seed, sensor=args.sensor
    )
    write_folder(dataset.recordings, args.out)
    Console(stderr=True).print(
        f"wrote {len(dataset)} recordings of {len(dataset.groups)} parts "
        f"({', '.join(dataset.channels)} at {dataset.sample_rate_hz:g} Hz, "
        f"event '{args.motion}') to {args.out}"
    )
    return 0
