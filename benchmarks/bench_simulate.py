"""How hard the simulator's sets are: size, decoys and the best plain step threshold.

For each motion, sensor and difficulty, 12 parts × 5 recordings (seed 0): the median
recording length and event sample, the share of recordings holding a decoy contact, and
the best plain threshold on one channel's sample-to-sample change |Δx| (the detector with
no learning; it fires at the first change ≥ θ; a hit within ±3 samples of the label, a false
alarm earlier, a miss otherwise), the best channel and θ over all recordings. Then the
long-log sets of 12 parts × 15 logs: logs, events and median log length. Deterministic.

    .venv/bin/python benchmarks/bench_simulate.py
"""

from __future__ import annotations

import numpy as np
from _common import machine

from core.simulation import dataset as sim
from core.simulation import simulate

TOLERANCE = 3


def best_step_threshold(ds) -> tuple[str, int, int]:
    """(channel, hits, false alarms) of the best |Δx| threshold over the whole dataset."""
    best = ("", -1, 0)
    for c, name in enumerate(ds.channels):
        pre, win = [], []
        for rec in ds:
            d, e = np.abs(np.diff(rec.data[:, c])), rec.events[0].index
            pre.append(d[: e - TOLERANCE - 1].max())
            win.append(d[e - TOLERANCE - 1 : e + TOLERANCE].max())
        pre, win = np.array(pre), np.array(win)
        for th in win:
            hits = int(((pre < th) & (th <= win)).sum())
            if hits > best[1]:
                best = (name, hits, int((pre >= th).sum()))
    return best


def decoy_share(motion: str, sensor: str, difficulty: str) -> float:
    if difficulty == "default":
        return 0.0
    protocol = "joints" if sensor == "joints" else "ft"
    found = []
    for p in range(1, 13):
        params, _ = sim.part(motion, 0, p, True)
        for r in range(1, 6):
            (cycle,), _, _ = sim.recording_cycles(motion, params, protocol, 0, p, r, True, False)
            found.append(cycle.decoy is not None)
    return float(np.mean(found))


def main() -> None:
    print(f"machine: {machine()}")
    print("| motion | sensor | difficulty | recordings | median length s | median event s "
          "| with a decoy | best step threshold: hits / false alarms / misses |")
    print("|---|---|---|---:|---:|---:|---:|---|")
    for motion in ("snap", "slide"):
        for sensor in ("ft", "joints"):
            for difficulty in ("default", "hard"):
                ds = simulate(motion, sensor=sensor, difficulty=difficulty)
                name, hits, fa = best_step_threshold(ds)
                length = np.median([r.n_samples for r in ds]) / 250
                ev = np.median([r.events[0].index for r in ds]) / 250
                print(f"| {motion} | {sensor} | {difficulty} | {len(ds)} | {length:.2f} "
                      f"| {ev:.2f} | {decoy_share(motion, sensor, difficulty):.0%} "
                      f"| {name}: {hits} / {fa} / {len(ds) - hits - fa} |")
    print()
    print("| long log | sensor | difficulty | logs | events | events per log | median length s |")
    print("|---|---|---|---:|---:|---:|---:|")
    for motion in ("snap", "slide"):
        for sensor, difficulty in (("ft", "default"), ("ft", "hard"), ("joints", "default"),
                                   ("joints", "hard")):
            ds = simulate(motion, sensor=sensor, difficulty=difficulty, per_part=15,
                          long_log=True)
            events = [len(r.events) for r in ds]
            length = np.median([r.n_samples for r in ds]) / 250
            print(f"| {motion} | {sensor} | {difficulty} | {len(ds)} | {sum(events)} "
                  f"| {min(events)}–{max(events)} | {length:.1f} |")


if __name__ == "__main__":
    main()
