"""Bounds of a job counted from its spec, and the ranges of its settings."""

from math import comb
from types import SimpleNamespace

import pytest

from core.search import JobSpec, max_units
from core.search.count import channel_stage_units
from core.search.staged import channel_units, subsets


def test_the_channel_stage_evaluates_only_subsets_of_at_most_max_channels():
    spec = JobSpec.create("snap", profile="standard", stages={"max_channels": 2})
    six = SimpleNamespace(channels=tuple("abcdef"))
    units = channel_units(spec, six)
    assert len(units) == 2 * (6 + 15) == channel_stage_units(6, 2)
    assert max(len(u.task["channels"]) for u in units) == 2
    assert len(subsets(6)) == 63 and len(subsets(6, 4)) == 63 - 6 - 1
    assert subsets(3, 10) == subsets(3)


def test_eighteen_channels_count_thousands_of_units_not_half_a_million():
    spec = JobSpec.create("snap", profile="standard")  # max_channels 4
    expected_channels = 2 * sum(comb(18, s) for s in range(1, 5))
    assert channel_stage_units(18, 4) == expected_channels == 8094
    # every subset would have been 2 · (2^18 − 1) = 524,286 units
    assert channel_stage_units(18, 18) == 524_286
    total = max_units(spec, 18)
    k, sweep = 4, len(spec.stages.sweep)
    s = spec.stages
    assert total == (expected_channels + 8 * k * sweep
                     + 3 * k * (len(s.primal_P) + len(s.dual_P) * len(s.dual_l))
                     + 3 * k * (s.refine_points + s.dual_refine_points ** 2) + 1)


def test_the_rnn_search_counts_its_two_sweeps_and_the_final_unit():
    spec = JobSpec.create("snap", procedure="rnn", profile="quick")
    assert max_units(spec, 7) == 2 * spec.stages.n_max + 1


@pytest.mark.parametrize(("settings", "stages", "named"), [
    ({"seeds": 10**9}, {}, "seeds"),
    ({"seeds": 101}, {}, "seeds"),
    ({"mining_iterations": 10**6}, {}, "mining_iterations"),
    ({"background_per_recording": 10**7}, {}, "background_per_recording"),
    ({"cost_fp": float("inf")}, {}, "cost_fp"),
    ({"cost_fn": float("nan")}, {}, "cost_fn"),
    ({"decision_threshold": float("nan")}, {}, "decision_threshold"),
    ({"threshold_horizon_s": float("inf")}, {}, "threshold_horizon_s"),
    ({"max_delay": 10**12}, {}, "max_delay"),
    ({}, {"primal_P": [10.0 ** (k / 100) for k in range(1000)]}, "grids"),
    ({}, {"dual_P": [1.0, float("inf")]}, "grid values"),
    ({}, {"refine_points": 1000}, "refine_points"),
    ({}, {"dual_refine_points": 1000}, "dual_refine_points"),
    ({}, {"p1": float("nan")}, "p1"),
    ({}, {"rnn_ratio": 10**6}, "RNN ratios"),
    ({}, {"sweep_step": 10**6}, "sweep_step"),
    ({}, {"n_max": 10**6}, "n_max"),
])
def test_settings_beyond_their_range_are_refused_naming_them(settings, stages, named):
    with pytest.raises(ValueError, match=named):
        JobSpec.create("snap", settings=settings, stages=stages)


def test_every_profile_is_within_the_ranges():
    for profile in ("quick", "standard", "paper"):
        assert max_units(JobSpec.create("snap", profile=profile), 6) < 5000
