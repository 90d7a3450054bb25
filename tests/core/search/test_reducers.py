"""Each reducer's selection rule, pinned on hand-made records (ties, penalties, grids)."""

import pytest

from core.preparation import PreparedData
from core.search import JobSpec
from core.search import rnn as rnn_search
from core.search.final import select
from core.search.grids import refined_grid
from core.search.staged import (
    SVMS,
    Candidate,
    best_subsets,
    chosen_npost,
    chosen_npre,
    coarse_points,
    subsets,
    svm_refine_units,
    svm_task,
)
from core.search.units import evaluation_key, evaluation_task


@pytest.fixture(scope="module")
def data(tiny_snap):
    return PreparedData.build(tiny_snap, "snap", seed=0)


def records(costs: dict) -> dict:
    """Records keyed like the search's units from {(kind, channels, npre, npost): costs}."""
    return {evaluation_key(evaluation_task(k, ch, pre, post)): {"costs": c, "cost": sum(c) / len(c)}
            for (k, ch, pre, post), c in costs.items()}


def channel_history(cost_of) -> dict:
    return {"channels": records({(k, s, 30, 30): cost_of(k, s)
                                 for s in subsets(3) for k in ("ls", "boost")})}


def test_best_subset_per_size_sums_ls_and_boost_per_seed_and_breaks_ties_by_order(data):
    spec = JobSpec.create("snap", profile="paper")

    def cost(kind, s):
        table = {("ls", (0,)): [4, 0], ("boost", (0,)): [0, 4],   # mean 2 each, sum 4
                 ("ls", (1,)): [3, 3], ("boost", (1,)): [0, 0],   # ls 3, sum 3
                 ("ls", (2,)): [1, 1], ("boost", (2,)): [5, 5],   # ls 1, sum 6
                 ("boost", (0, 1)): [1, 1], ("boost", (0, 2)): [1, 1]}  # tie for boost size 2
        return table.get((kind, s), [9, 9])

    kept = {(c.initial, len(c.channels)): c.channels
            for c in best_subsets(spec, data, channel_history(cost))}
    assert kept[("ls", 1)] == (2,)
    assert kept[("boost", 1)] == (1,)
    assert kept[("ls+boost", 1)] == (1,)  # 3 + 0 beats 4 + 0 (per seed: [3, 3] vs [4, 4])
    assert kept[("boost", 2)] == (0, 1)  # equal costs: the first subset in order
    assert kept[("ls", 3)] == (0, 1, 2)  # the only subset of size 3


def test_npost_by_j1_and_npre_by_j2_with_ties_to_the_smaller_value(data):
    spec = JobSpec.create("snap", profile="paper", stages={"max_channels": 1})
    history = channel_history(lambda k, s: [0.0] if s == (0,) else [5.0])
    # J1 = J + 0.09·npost²: J falls from 10 to 0 at npost 10; npost 3 has J = 1.0 → J1 1.81
    j_npost = {v: ([0.0] if v >= 10 else [1.0] if v == 3 else [10.0]) for v in range(31)}
    history["npost"] = records({(k, (0,), 30, v): j_npost[v]
                                for v in range(31) for k in ("ls", "boost")})
    kept = chosen_npost(spec, data, history)
    assert {c.initial: c.npost for c in kept} == {"ls": 3, "boost": 3, "ls+boost": 3}
    # J2 = J + 0.5·npre: for LS, npre 4 (2 + 2) ties npre 8 (0 + 4) → the smaller npre;
    # for ls+boost J doubles (LS + AdaBoost): npre 4 gives 4 + 2, npre 8 gives 0 + 4 → 8
    j_npre = {v: ([2.0] if v == 4 else [0.0] if v == 8 else [9.0]) for v in range(31)}
    history["npre"] = records({(k, (0,), v, 3): j_npre[v]
                               for v in range(31) for k in ("ls", "boost")})
    chosen = {c.initial: (c.npre, c.npost) for c in chosen_npre(spec, data, history)}
    assert chosen["ls"] == (4, 3)
    assert chosen["ls+boost"] == (8, 3)


def test_refined_grid_spans_half_a_coarse_step_around_the_best():
    assert refined_grid((0.01, 0.1, 1.0, 10.0), 1.0, 3) == (0.316228, 1.0, 3.16228)
    assert refined_grid((0.01, 0.1, 1.0), 0.01, 3) == (0.00316228, 0.01, 0.0316228)  # at an end
    assert refined_grid((2.0,), 2.0, 3) == (0.632456, 2.0, 6.32456)  # one point: factor 10
    assert refined_grid((1.0, 100.0), 100.0, 1) == (100.0,)


def test_svm_refinement_adds_only_points_not_already_evaluated():
    spec = JobSpec.create("snap", profile="quick")
    c = Candidate("ls", (0,), 2, 1)
    coarse = {}
    for kind in SVMS:
        for point in coarse_points(spec, kind):
            cost = 0.0 if point in ((1.0, None), (100.0, 10.0)) else 3.0
            coarse[evaluation_key(svm_task(kind, point, c))] = {"costs": [cost], "cost": cost}
    units = svm_refine_units(spec, [c], coarse)
    primal = sorted(u.task["params"]["P"] for u in units if u.task["kind"] == "primal_svm")
    assert primal == [0.1, 10.0]  # 1.0 itself was a coarse point
    dual = {(u.task["params"]["P"], u.task["params"]["length_scale"])
            for u in units if u.task["kind"] == "dual_svm"}
    # quick: 2 × 2 around (P 100, l 10·D) half a coarse step away; D = 1 × (2+1+1) = 4
    assert dual == {(10.0, 12.6491), (10.0, 126.491), (1000.0, 12.6491), (1000.0, 126.491)}
    assert all(u.key not in coarse for u in units)


def candidate(kind, cost, npost=2, channels=(0,), npre=3, **params):
    return {"kind": kind, "initial": "ls", "channels": channels, "npre": npre,
            "npost": npost, "params": params, "cost": cost}


def test_selection_lowest_cost_then_smaller_npost_then_smaller_model():
    assert select([candidate("ls", 2.0), candidate("dual_svm", 1.0)])["kind"] == "dual_svm"
    tie = [candidate("ls", 1.0, npost=5), candidate("dual_svm", 1.0, npost=2)]
    assert select(tie)["kind"] == "dual_svm"  # smaller npost first
    same = [candidate("dual_svm", 1.0, P=1.0, length_scale=10.0),
            candidate("primal_svm", 1.0, P=1.0), candidate("boost", 1.0),
            candidate("ls", 1.0, channels=(0, 1))]
    assert select(same)["kind"] == "primal_svm"  # fewer channels, then the simpler kind
    grid = [candidate("dual_svm", 1.0, P=10.0, length_scale=5.0),
            candidate("dual_svm", 1.0, P=1.0, length_scale=5.0),
            candidate("dual_svm", 1.0, P=1.0, length_scale=50.0)]
    assert select(grid)["params"] == {"P": 1.0, "length_scale": 50.0}


def test_rnn_grows_to_the_first_perfect_f1_then_lowers_npost_while_it_holds():
    spec = JobSpec.create("snap", procedure="rnn", profile="quick", stages={"n_max": 6})
    f1_grow = {1: 0.8, 2: 0.9, 3: 1.0, 4: 0.95, 5: 1.0, 6: 1.0}
    history = {"rnn_grow": {u.key: {"f1": f1_grow[u.task["npre"]]}
                            for u in rnn_search.grow_units(spec)}}
    assert rnn_search.grown(spec, history) == (3, 1.0)
    lower = rnn_search.lower_units(spec, history)
    assert [(u.task["npre"], u.task["npost"]) for u in lower] == [(3, 0), (3, 1), (3, 2)]
    f1_lower = {0: 1.0, 1: 0.9, 2: 1.0}  # holds at 2, drops at 1 → npost 2 (not 0)
    history["rnn_lower"] = {u.key: {"f1": f1_lower[u.task["npost"]]} for u in lower}
    assert rnn_search.lowered(spec, history) == (3, 2)
    never = {u.key: {"f1": [0.5, 0.7, 0.7, 0.6, 0.6, 0.6][u.task["npre"] - 1]}
             for u in rnn_search.grow_units(spec)}
    assert rnn_search.grown(spec, {"rnn_grow": never}) == (2, 0.7)  # best F1, smaller n
