"""Suggested events (``core.suggestions``) against the simulator's true events.

For each motion and sensor, ``--seeds`` datasets of 12 parts × 5 recordings: the share
of recordings whose best (rank 1) suggestion lies within ±2 samples of the true event, the
same for the best of the top 3, the median |offset|, and the time per recording, on the
default and on the ``difficulty="hard"`` simulator (whose labels are an operator's, within
±2 samples of the model instant). The peer, measured in the same process, is the obvious
method: the sample after the largest norm of the standardised derivative (no change-point
placement).

    .venv/bin/python benchmarks/bench_suggestions.py [--seeds 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _common import machine

from core.simulation import simulate
from core.suggestions import change_strength, suggest_events

TOLERANCE = 2


def peak_only(data: np.ndarray) -> int:
    z = change_strength(data)
    return int(np.argmax(np.sqrt((z ** 2).sum(axis=1)))) + 1


def evaluate(motion: str, sensor: str, seeds: int, difficulty: str) -> dict:
    best, top3, peer, seconds = [], [], [], []
    for seed in range(seeds):
        for rec in simulate(motion, parts=12, per_part=5, seed=seed, sensor=sensor,
                            difficulty=difficulty):
            truth = rec.events[0].index
            started = time.perf_counter()
            found = suggest_events(rec.data, limit=3, min_separation=25)
            seconds.append(time.perf_counter() - started)
            best.append(found[0].index - truth)
            top3.append(min((abs(s.index - truth) for s in found), default=10**9))
            peer.append(peak_only(rec.data) - truth)
    best, peer = np.abs(best), np.abs(peer)
    return {"n": best.size, "best": np.mean(best <= TOLERANCE),
            "top3": np.mean(np.asarray(top3) <= TOLERANCE), "median": np.median(best),
            "peer": np.mean(peer <= TOLERANCE), "ms": 1000 * np.median(seconds)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args()
    print(f"machine: {machine()}")
    print("| motion | sensor | difficulty | recordings | best within ±2 | top 3 within ±2 "
          "| median abs offset | peer (peak only) within ±2 | ms per recording |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|")
    for difficulty in ("default", "hard"):
        for motion in ("snap", "slide"):
            for sensor in ("ft", "joints"):
                r = evaluate(motion, sensor, args.seeds, difficulty)
                print(f"| {motion} | {sensor} | {difficulty} | {r['n']} "
                      f"| {r['best']:.1%} | {r['top3']:.1%} | {r['median']:.0f} "
                      f"| {r['peer']:.1%} | {r['ms']:.2f} |")


if __name__ == "__main__":
    main()
