"""The local process-pool executor: same result as in-process, whatever the worker count."""

import json

from core.preparation import PreparedData
from core.search import JobSpec, run_plan
from workers.local import LocalExecutor


def canonical(result: dict) -> str:
    return json.dumps(result, sort_keys=True)


def test_one_or_two_workers_and_in_process_give_the_same_result(tiny_snap):
    spec = JobSpec.create("snap", profile="quick", seed=3)
    data = PreparedData.build(tiny_snap, "snap", spec.settings, spec.seed)
    events: list[tuple[str, int, int]] = []
    one, history1, seconds = LocalExecutor(1).run(spec, data)
    two, history2, _ = LocalExecutor(2, lambda *e: events.append(e)).run(spec, data)
    here, _ = run_plan(spec, data)
    assert canonical(one) == canonical(two) == canonical(here)
    assert history1 == history2
    assert set(seconds) == set(history1) and all(s >= 0 for s in seconds.values())
    # progress: each stage from 0 to its total, never backwards
    for stage, records in history2.items():
        seen = [(done, total) for s, done, total in events if s == stage]
        assert seen[0] == (0, len(records)) and seen[-1] == (len(records), len(records))
        assert [d for d, _ in seen] == sorted(d for d, _ in seen)
