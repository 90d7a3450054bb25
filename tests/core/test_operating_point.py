"""The operating point (SPEC §3): the validation threshold curve and a false-alarm budget."""

import numpy as np
import pytest

from core.config import DetectorConfig, Settings
from core.evaluation import stream_replay, summarise_replay
from core.fitting import fit_detector
from core.operating_point import candidate_thresholds, choose_threshold
from core.simulation import simulate

CONFIG = DetectorConfig("ls", ("Fz",), npre=3, npost=1)
# a low configured threshold: the replay at it raises false alarms, the case of a budget
LOW = -0.7


@pytest.fixture(scope="module")
def snap():
    return simulate("snap", parts=8, per_part=4, seed=1)


@pytest.fixture(scope="module")
def default(snap):
    return fit_detector(snap, "snap", CONFIG, _settings(), seed=0)


def _settings(**extra) -> Settings:
    return Settings(seeds=1, mining_iterations=2, decision_threshold=LOW, **extra)


def _validation(snap, result):
    return [r for r in snap.recordings if r.name in result.validation_names]


def test_candidates_sit_just_below_each_peak_and_include_one_above_all():
    scans = [np.array([np.nan, 0.1, 0.5, 0.2, 0.9, 0.9, 0.3])]
    thresholds = candidate_thresholds(scans, include=0.0)
    assert thresholds == sorted(thresholds)
    assert thresholds[-1] == 0.9  # nothing scores above it
    assert np.nextafter(0.5, -np.inf) in thresholds and np.nextafter(0.9, -np.inf) in thresholds
    assert 0.0 in thresholds
    many = [np.sin(np.arange(5000) * 0.37) * np.arange(5000)]
    assert len(candidate_thresholds(many, include=0.0, max_points=50)) <= 51


def test_the_curve_is_the_replay_at_each_threshold(snap, default):
    curve = default.selected()["threshold_curve"]
    assert 2 <= len(curve) <= 201
    assert [p["threshold"] for p in curve] == sorted(p["threshold"] for p in curve)
    assert curve[-1]["hits"] == 0 and curve[-1]["false_alarms"] == 0
    validation = _validation(snap, default)
    hours = sum(len(r.data) for r in validation) / default.detector.sample_rate_hz / 3600
    det, s = default.detector, default.settings
    for point in curve[:: max(1, len(curve) // 7)]:
        replayed = summarise_replay(stream_replay(
            det, validation, "snap", threshold=point["threshold"], tolerance=s.label_tolerance,
            max_delay=s.max_delay), det.sample_rate_hz)
        assert {k: point[k] for k in ("hits", "misses", "false_alarms", "delay_ms_median")} == {
            k: replayed[k] for k in ("hits", "misses", "false_alarms", "delay_ms_median")}
        assert point["false_alarms_per_hour"] == pytest.approx(point["false_alarms"] / hours)
    at_default = next(p for p in curve if p["threshold"] == LOW)
    stream = default.selected()["validation"]["stream"]
    assert (at_default["hits"], at_default["false_alarms"]) == (stream["hits"],
                                                                stream["false_alarms"])


def test_a_budget_picks_the_most_hits_within_it_on_validation(snap, default):
    curve = default.selected()["threshold_curve"]
    at_default = next(p for p in curve if p["threshold"] == LOW)
    assert at_default["false_alarms"] > 0  # the case the budget is for
    budget = 0.0
    chosen = fit_detector(snap, "snap", CONFIG, _settings(max_false_alarms_per_hour=budget),
                          seed=0)
    selected = chosen.selected()
    point = choose_threshold(curve, budget)
    assert selected["decision_threshold"] == point["threshold"] == chosen.detector.threshold
    assert selected["threshold_curve"] == curve  # same model, same curve
    stream = selected["validation"]["stream"]
    assert stream["false_alarms"] == point["false_alarms"] == 0
    assert stream["hits"] == point["hits"] == max(p["hits"] for p in curve
                                                  if p["false_alarms"] == 0)
    assert point["hits"] > 0 and point["threshold"] > LOW


def test_choice_ties_go_to_the_least_delay_then_the_lowest_threshold():
    curve = [
        {"threshold": 0.1, "hits": 5, "false_alarms_per_hour": 9.0, "delay_ms_median": 1.0},
        {"threshold": 0.2, "hits": 4, "false_alarms_per_hour": 1.0, "delay_ms_median": 8.0},
        {"threshold": 0.3, "hits": 4, "false_alarms_per_hour": 0.5, "delay_ms_median": 6.0},
        {"threshold": 0.4, "hits": 4, "false_alarms_per_hour": 0.0, "delay_ms_median": 6.0},
    ]
    assert choose_threshold(curve, 1.0)["threshold"] == 0.3
    assert choose_threshold(curve, 10.0)["threshold"] == 0.1
    with pytest.raises(ValueError, match="budget"):
        choose_threshold(curve[:1], 1.0)


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), "3", True])
def test_the_budget_is_range_checked(bad):
    with pytest.raises(ValueError, match="max_false_alarms_per_hour"):
        Settings(max_false_alarms_per_hour=bad)
    assert Settings().max_false_alarms_per_hour is None


def test_past_the_cap_the_event_peaks_and_the_highest_others_are_kept():
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 1.0, 4000)
    thresholds = candidate_thresholds([noise], include=0.0, max_points=40,
                                      event_peaks=[0.123, 0.456])
    assert len(thresholds) <= 41
    for peak in (0.123, 0.456):
        assert np.nextafter(peak, -np.inf) in thresholds
    peaks = np.sort(noise[1:-1][(noise[1:-1] >= noise[:-2]) & (noise[1:-1] > noise[2:])])
    assert thresholds[-1] == peaks[-1]
    for high in peaks[-10:-1]:
        assert np.nextafter(high, -np.inf) in thresholds
