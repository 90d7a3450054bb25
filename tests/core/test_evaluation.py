"""Evaluation (SPEC §3): window metrics, stream replay and the threshold baseline."""

import numpy as np
import pytest

from core.evaluation import (
    classify_detections,
    fit_threshold_baseline,
    saved_ms,
    stream_replay,
    summarise_replay,
    threshold_replay,
    window_metrics,
)
from core.preprocessing import Preprocessing
from core.recordings import Event, Recording
from core.runtime import Detector


def test_window_metrics_cost_precision_recall_f1():
    y = np.array([1, 1, 1, -1, -1, -1, -1])
    scores = np.array([2.0, 1.0, -1.0, 3.0, -2.0, -2.0, -0.5])
    m = window_metrics(y, scores, cost_fp=10.0, cost_fn=1.0)
    assert (m["tp"], m["fp"], m["fn"], m["tn"]) == (2, 1, 1, 3)
    assert m["cost"] == 10.0 * 1 + 1.0 * 1  # S eq. (1)
    assert m["precision"] == pytest.approx(2 / 3) and m["recall"] == pytest.approx(2 / 3)
    assert m["f1"] == pytest.approx(2 / 3)  # K eq. (7)
    perfect = window_metrics(y, np.where(y > 0, 1.0, -1.0), cost_fp=1, cost_fn=1)
    assert perfect["f1"] == 1.0 and perfect["cost"] == 0.0


def test_detections_are_hits_within_the_anchor_interval_else_false_alarms():
    events = np.array([50, 200])
    fired = np.array([49, 53, 55, 60, 61, 120])
    o = classify_detections("r", fired, events, npost=3, tolerance=2, max_delay=5)
    # anchors 46 (fa), 50 (hit), 52 (same event), 57 (= 50+2+5, still inside), 58 (fa), 117 (fa)
    assert o.hits == {50: 53}
    assert o.false_alarms == [49, 61, 120]
    assert o.misses == [200]
    summary = summarise_replay([o], 250.0)
    assert summary["hits"] == 1 and summary["false_alarms"] == 3 and summary["misses"] == 1
    assert summary["delay_ms_median"] == pytest.approx(3 * 4.0)  # (53 − 50) samples of 4 ms


def step_recording(name, step_at, n=150, events=None, level=5.0, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.normal(scale=0.1, size=(n, 2))
    x[step_at:, 1] += level
    evs = tuple(Event("snap", e) for e in (events if events is not None else [step_at]))
    return Recording(name, x, ("a", "b"), 250.0, name, evs)


def step_detector(npost=0):
    return Detector(
        kind="ls",
        params={"coef": np.r_[np.zeros(npost), 1.0], "intercept": np.array(-2.5)},
        dataset_channels=("a", "b"),
        channel_indices=(1,),
        npre=0,
        npost=npost,
        preprocessing=Preprocessing("baseline", 10, np.ones(2)),
        sample_rate_hz=250.0,
    )


def test_stream_replay_runs_the_runtime_in_first_and_continuous_mode():
    det = step_detector()
    one = step_recording("one", 70)
    [first] = stream_replay(det, [one], "snap", mode="first", tolerance=2, max_delay=5)
    assert first.detections == [70] and first.hits == {70: 70} and not first.false_alarms
    # a long log: the level stays up, so after the refractory period it fires again
    log = step_recording("log", 40, n=200, events=[40])
    [cont] = stream_replay(
        det, [log], "snap", mode="continuous", tolerance=2, max_delay=5, refractory=50
    )
    assert cont.detections == [40, 90, 140, 190]
    assert cont.hits == {40: 40} and cont.false_alarms == [90, 140, 190]


def test_threshold_baseline_has_no_false_alarm_on_training_and_fires_late():
    rng = np.random.default_rng(5)
    train = []
    for k in range(4):
        n, event = 200, 80 + 5 * k
        x = rng.normal(scale=0.05, size=(n, 2))
        x[:event, 1] += np.linspace(0, 1.0, event)  # build-up before the event …
        x[event:, 1] += 0.5  # … a drop at it …
        x[event + 20 :, 1] += np.linspace(0, 6.0, n - event - 20)  # … then contact force
        train.append(Recording(f"r{k}", x, ("noise", "force"), 250.0, f"g{k}",
                               (Event("snap", event),)))
    fitted = fit_threshold_baseline(
        train, "snap", mode="first", tolerance=2, baseline_samples=10, horizon_s=1.0
    )
    assert fitted.channel == "force" and fitted.polarity == 1
    outcomes = threshold_replay(fitted, train, "snap", mode="first", tolerance=2, horizon=250)
    assert all(not o.false_alarms and not o.misses for o in outcomes)
    assert all(s - e > 20 for o in outcomes for e, s in o.hits.items())  # only the contact
    learned = [classify_detections(o.name, np.array([e + 3]), np.array([e]), npost=3,
                                   tolerance=2, max_delay=5) for o in outcomes
               for e in o.hits]
    saved = saved_ms(learned, outcomes, 250.0)
    assert len(saved) == 4 and min(saved) > 60.0


def test_a_detection_in_two_event_intervals_belongs_to_the_later_event():
    # intervals [98, 227] and [178, 307] overlap; a detection at anchor 200 follows event 180
    o = classify_detections("log", np.array([200]), np.array([100, 180]), npost=0,
                            tolerance=2, max_delay=125)
    assert o.hits == {180: 200} and o.misses == [100]
