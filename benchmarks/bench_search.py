"""Wall time of whole searches on the local process pool, 1 and 2 workers.

    .venv/bin/python benchmarks/bench_search.py [--profiles quick standard paper]
        [--procedure staged] [--runs 3] [--sensor ft]

Dataset: ``transient simulate --motion snap`` (60 recordings, 12 parts × 5, seed 0).
Each (profile, workers) is run ``--runs`` times (the paper profile once unless asked) and
the median is printed with the 2-worker speedup, as a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from _common import machine

from core.preparation import PreparedData
from core.search import JobSpec
from core.simulation import simulate
from workers.local import LocalExecutor


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--profiles", nargs="+", default=["quick", "standard", "paper"])
    parser.add_argument("--procedure", default="staged")
    parser.add_argument("--sensor", default="ft")
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    dataset = simulate("snap", seed=0, sensor=args.sensor)
    print(f"machine: {machine()}\n")
    print(f"dataset: simulate('snap', sensor={args.sensor!r}): {len(dataset)} recordings, "
          f"procedure {args.procedure}\n")
    print("| profile | units | 1 worker (s) | 2 workers (s) | speedup | runs | selected |")
    print("|---|---|---|---|---|---|---|")
    for profile in args.profiles:
        spec = JobSpec.create("snap", procedure=args.procedure, profile=profile)
        data = PreparedData.build(dataset, "snap", spec.settings, spec.seed)
        runs = 1 if profile == "paper" and args.runs > 1 else args.runs
        medians, results = {}, {}
        for workers in (1, 2):
            times = []
            for _ in range(runs):
                start = time.perf_counter()
                result, history, _ = LocalExecutor(workers).run(spec, data)
                times.append(time.perf_counter() - start)
            medians[workers] = statistics.median(times)
            results[workers] = json.dumps(result, sort_keys=True)
        assert results[1] == results[2], "1 and 2 workers disagree"
        chosen = json.loads(results[2])["selected"]
        stream = chosen["validation"]["stream"]
        summary = (f"{chosen['kind']} {'+'.join(chosen['channels'])} npre {chosen['npre']} "
                   f"npost {chosen['npost']}; {stream['hits']}/{stream['recordings']} hits, "
                   f"{stream['false_alarms']} FA")
        units = sum(len(r) for r in history.values())
        print(f"| {profile} | {units} | {medians[1]:.1f} | {medians[2]:.1f} | "
              f"{medians[1] / medians[2]:.2f}× | {runs} | {summary} |", flush=True)


if __name__ == "__main__":
    main()
