"""One configuration end to end on simulated data (SPEC §3): split, train, evaluate."""

import numpy as np
import pytest

from core.config import DetectorConfig, Settings
from core.fitting import fit_detector
from core.simulation import simulate


@pytest.fixture(scope="module")
def snap():
    return simulate("snap", parts=8, per_part=4, seed=1)


def test_a_linear_detector_beats_the_threshold_baseline_on_simulated_snaps(snap):
    config = DetectorConfig("ls", snap.channels, npre=10, npost=3)
    result = fit_detector(snap, "snap", config, Settings(seeds=1), seed=0)
    assert not set(result.train_names) & set(result.validation_names)
    assert result.settings.offset == "baseline" and result.settings.replay == "first"
    selected = result.selected()
    stream = selected["validation"]["stream"]
    # 8 groups: 2 held out for test, 3 of the other 6 validate
    assert stream["recordings"] == len(result.validation_names) == 12
    assert stream["hits"] >= 10 and stream["false_alarms"] <= 2
    test = selected["test"]["stream"]
    assert test["recordings"] == 8 and test["hits"] >= 6 and test["false_alarms"] <= 2
    assert stream["delay_ms_max"] <= (3 + 2 + 25) * 4.0  # within the hit interval
    baseline = selected["threshold_baseline"]
    assert baseline["saved_ms_median"] > 0  # the learned detector fires earlier
    assert set(selected) >= {"kind", "channels", "npre", "npost", "params", "validation"}


def test_fitting_is_deterministic_for_a_seed(snap):
    config = DetectorConfig("primal_svm", ("Fz", "Ty"), npre=8, npost=2, params={"P": 0.5})
    a = fit_detector(snap, "snap", config, seed=3)
    b = fit_detector(snap, "snap", config, seed=3)
    assert a.selected() == b.selected()
    rec = snap.recordings[0].data
    np.testing.assert_array_equal(a.detector.scan(rec), b.detector.scan(rec))
    assert a.selected()["params"]["P"] == 0.5


def test_unknown_labels_and_channels_are_clear_errors(snap):
    with pytest.raises(ValueError, match="no event labelled 'slide'"):
        fit_detector(snap, "slide", DetectorConfig("ls", ("Fz",), 2, 2))
    with pytest.raises(ValueError, match="unknown channels"):
        fit_detector(snap, "snap", DetectorConfig("ls", ("Fw",), 2, 2))


@pytest.mark.parametrize("kind", ["ls", "boost", "primal_svm", "dual_svm", "rnn"])
def test_a_trained_detector_scans_as_it_streams_and_as_it_was_validated(snap, kind):
    params = {"length_scale": 60.0} if kind == "dual_svm" else {}
    config = DetectorConfig(kind, ("Fz", "Tx"), npre=6, npost=2, params=params)
    result = fit_detector(snap, "snap", config, Settings(mining_iterations=2), seed=0)
    det = result.detector
    validation = [r for r in snap.recordings if r.name in result.validation_names]
    scanned = det.scan(validation[0].data)
    det.reset()
    pushed = np.array([np.nan if (s := det.score_sample(x)) is None else s
                       for x in validation[0].data])
    np.testing.assert_allclose(pushed, scanned, rtol=1e-9, atol=1e-9)
    # the validation windows' scores are the runtime's scores at their anchors + npost
    ws = result.validation_windows
    first = ws.recording == 0
    np.testing.assert_allclose(
        scanned[ws.anchor[first] + 2], result.estimator.decision_function(ws.X[first]),
        rtol=1e-9, atol=1e-9,
    )
