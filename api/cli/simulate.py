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
        choices=("ft", "joints", "ft+joints"),
        default="ft",
        help="ft: Fx..Tz of the sensor beneath the fixture; joints: 7 joint torques tau1..tau7 "
        "(noisier, slower approach); ft+joints: 13 channels Fx..Tz, tau1..tau7 of the same "
        "motion",
    )
    p.add_argument(
        "--difficulty",
        choices=("default", "hard"),
        default="default",
        help="hard: datasheet sensor noise and drift, wider part-to-part stiffness and "
        "friction, longer approaches, a decoy contact before the event in about a third of "
        "the recordings, labels within ±2 samples of the model instant; joints: the snap as "
        "a 1-2 sample step of 3-21x the noise on two joints, per-part posture and gravity, "
        "friction, servo ripple, drift",
    )
    p.add_argument(
        "--long-log",
        action="store_true",
        help="each recording a continuous log of at most 10 s holding as many whole cycles "
        "(approach, event, stop, retract, idle) as fit, one event per cycle: ~11 snap / 8 "
        "slide events per recording with ft (hard: 4-7), 2-4 with joints (hard: 2-3); e.g. "
        "--per-part 15: 180 logs, ~1,950 snap events",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from core.recordings import write_folder
    from core.simulation import simulate

    from . import UserError

    if args.parts < 2 or args.per_part < 1:
        raise UserError("need --parts ≥ 2 (the split is by part) and --per-part ≥ 1")
    dataset = simulate(
        args.motion, parts=args.parts, per_part=args.per_part, seed=args.seed,
        sensor=args.sensor, difficulty=args.difficulty, long_log=args.long_log,
    )
    write_folder(dataset.recordings, args.out)
    events = sum(len(r.events) for r in dataset)
    Console(stderr=True).print(
        f"wrote {len(dataset)} recordings of {len(dataset.groups)} parts, {events} events "
        f"({', '.join(dataset.channels)} at {dataset.sample_rate_hz:g} Hz, "
        f"event '{args.motion}') to {args.out}"
    )
    return 0
