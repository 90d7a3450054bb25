"""Plot every recording of a dataset aligned at its event, like S Fig. 2 and Fig. 5.

    python examples/plot_aligned.py                       # the three simulated figures in docs/
    python examples/plot_aligned.py DIR --label snap --out fig.png   # a recorded folder

A folder in the format of SPEC §2 is read with ``core.recordings.load_folder``; without
one, the simulator's default datasets (12 parts × 5 recordings, seed 0) are plotted.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.plots import plot_aligned
from core.simulation import simulate

DOCS = Path(__file__).resolve().parents[1] / "docs"
SIMULATED = (
    ("snap", "ft", "simulated_snap.png"),
    ("slide", "ft", "simulated_slide.png"),
    ("snap", "joints", "simulated_snap_joints.png"),
)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", nargs="?", help="a recordings folder (labels.json + CSV)")
    parser.add_argument("--label", default="snap", help="the event label to align at")
    parser.add_argument("--out", type=Path, help="output image (default: docs/aligned.png)")
    parser.add_argument("--seed", type=int, default=0, help="simulator seed")
    args = parser.parse_args(argv)
    if args.folder:
        from core.recordings import load_folder

        dataset = load_folder(args.folder)
        print(plot_aligned(dataset, args.label, args.out or DOCS / "aligned.png"))
        return
    for motion, sensor, name in SIMULATED:
        dataset = simulate(motion, sensor=sensor, seed=args.seed)
        source = "force/torque sensor" if sensor == "ft" else "joint torques"
        title = (
            f"Simulated {motion} motion, {source}: {len(dataset)} recordings "
            f"(12 parts × 5), aligned at the {motion} (t = 0)"
        )
        print(plot_aligned(dataset, motion, DOCS / name, title=title))


if __name__ == "__main__":
    main()
