"""A released detector replayed over a dataset (core.detection.evaluate_bundle): the job's
stream replay per recording and in total, channels matched by name."""

import numpy as np
import pytest

from core.detection import evaluate_bundle, select_groups
from core.evaluation import stream_replay, summarise_replay
from core.recordings import Recording
from tests.core.test_evaluation import step_detector, step_recording

MANIFEST = {"replay": {"label": "snap", "tolerance": 2, "max_delay": 5}}


def test_rows_and_totals_are_the_stream_replays():
    det = step_detector()
    recordings = [step_recording("one", 70), step_recording("two", 40, events=[100])]
    result = evaluate_bundle(det, MANIFEST, recordings)
    outcomes = stream_replay(det, recordings, "snap", tolerance=2, max_delay=5)
    assert result["totals"] == summarise_replay(outcomes, 250.0)
    one, two = result["recordings"]
    assert one == {"name": "one", "group": "one", "events": 1, "hits": 1, "misses": 0,
                   "false_alarms": 0, "delays_ms": [0.0], "detections": [70],
                   "missed_events": [], "false_alarm_detections": []}
    assert (two["hits"], two["misses"], two["false_alarms"]) == (0, 1, 1)
    assert two["missed_events"] == [100] and two["false_alarm_detections"] == [40]


def test_channels_are_matched_by_name_and_a_missing_one_is_named():
    det = step_detector()
    rec = step_recording("one", 70)
    extra = np.column_stack([np.zeros(rec.n_samples), rec.data[:, ::-1]])
    reordered = Recording("one", extra, ("c", "b", "a"), 250.0, "one", rec.events)
    assert evaluate_bundle(det, MANIFEST, [reordered]) == evaluate_bundle(det, MANIFEST, [rec])
    lacking = Recording("one", rec.data, ("a", "z"), 250.0, "one", rec.events)
    with pytest.raises(ValueError, match="'b'"):
        evaluate_bundle(det, MANIFEST, [lacking])
    with pytest.raises(ValueError, match="label"):
        evaluate_bundle(det, {}, [rec])


def test_groups_select_recordings_and_unknown_groups_are_named():
    recordings = [step_recording("one", 70), step_recording("two", 40)]
    assert [r.name for r in select_groups(recordings, ["two"])] == ["two"]
    assert select_groups(recordings, []) == recordings
    with pytest.raises(ValueError, match="nowhere"):
        select_groups(recordings, ["nowhere", "one"])
