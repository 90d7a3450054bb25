"""Running a released detector on one recording, as the server and `transient detect` do:
the detector's columns matched by name (other channels may be absent), the detections of its
trigger (threshold, mode, refractory period, arming; :meth:`Detector.detect`), and — when the
recording carries events of the detector's label — the stream-replay outcome (SPEC §3);
and the same replay over a whole dataset (:func:`evaluate_bundle`, `transient evaluate`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from .evaluation import (
    ReplayOutcome,
    ThresholdBaseline,
    classify_detections,
    horizon_samples,
    stream_replay,
    summarise_replay,
    threshold_replay,
)
from .recordings import Recording
from .runtime import Detector, detections


def columns_for(detector: Detector, recording: Recording) -> dict[str, np.ndarray]:
    """The recording's columns of the channels the detector reads, by name (ValueError if
    one lacks); the recording may hold only those."""
    missing = [c for c in detector.channels if c not in recording.channels]
    if missing:
        raise ValueError(f"the recording lacks the detector's channels {missing}; it has "
                         f"{list(recording.channels)}")
    if recording.sample_rate_hz != detector.sample_rate_hz:
        raise ValueError(f"the recording is sampled at {recording.sample_rate_hz} Hz, the "
                         f"detector at {detector.sample_rate_hz} Hz")
    data = np.asarray(recording.data)
    return {c: data[:, recording.channels.index(c)] for c in detector.channels}


def baseline_of(manifest: Mapping[str, Any], recording: Recording,
                baseline_samples: int) -> ThresholdBaseline | None:
    """The threshold detector the manifest compares against (SPEC §3), if it has one and
    the recording holds its channel."""
    b = manifest.get("threshold_baseline")
    if not b or b.get("channel") not in recording.channels:
        return None
    polarity = 1 if b["direction"] == "above" else -1
    return ThresholdBaseline(b["channel"], recording.channels.index(b["channel"]),
                             polarity, polarity * float(b["threshold"]), baseline_samples)


def _baseline_outcome(detector, manifest, recording, label, replay, ours):
    baseline = baseline_of(manifest, recording, detector.preprocessing.baseline_samples)
    if baseline is None:
        return None
    rate = detector.sample_rate_hz
    horizon = horizon_samples(replay.get("threshold_horizon_s", 1.0), rate)
    (theirs,) = threshold_replay(baseline, [recording], label, mode=detector.mode,
                                 tolerance=replay.get("tolerance", 0), horizon=horizon,
                                 arming=detector.arming)
    saved = [(theirs.hits[e] - s) * 1000.0 / rate for e, s in ours.hits.items()
             if e in theirs.hits]
    return {**summarise_replay([theirs], rate), "channel": baseline.channel,
            "saved_ms_median": float(np.median(saved)) if saved else None}


def detect_recording(detector: Detector, manifest: Mapping[str, Any],
                     recording: Recording) -> dict[str, Any]:
    """``{samples, detections: [{index, t, score}], false_alarms, missed, stream,
    threshold_baseline}`` of one recording. When it carries events of the detector's label,
    ``false_alarms`` lists the detections in no event's interval (the others are hits),
    ``missed`` the events no detection hit, and ``stream`` and ``threshold_baseline`` hold
    the replay's totals; otherwise those are ``None``."""
    replay = manifest.get("replay", {})
    data = columns_for(detector, recording)
    scores = detector.scan(data)
    fired = detections(scores, detector.threshold, detector.mode, detector.refractory,
                       detector.arming)  # = detector.detect(data), without scanning twice
    found = [{"index": int(s), "t": float(s / detector.sample_rate_hz),
              "score": float(scores[s])} for s in fired]
    label = replay.get("label")
    stream = baseline = missed = false_alarms = None
    if label is not None and recording.event_indices(label).size:
        outcome = classify_detections(recording.name, fired, recording.event_indices(label),
                                      npost=detector.npost,
                                      tolerance=replay.get("tolerance", 0),
                                      max_delay=replay.get("max_delay", 0))
        stream = summarise_replay([outcome], detector.sample_rate_hz)
        false_alarms, missed = outcome.false_alarms, outcome.misses
        baseline = _baseline_outcome(detector, manifest, recording, label, replay, outcome)
    return {"samples": int(recording.data.shape[0]), "detections": found,
            "false_alarms": false_alarms, "missed": missed, "stream": stream,
            "threshold_baseline": baseline}


def restricted(detector: Detector, recording: Recording) -> Recording:
    """The recording reduced to the detector's channels, in its order (:func:`columns_for`:
    matched by name, so an outside dataset may order or extend its channels freely)."""
    columns = columns_for(detector, recording)
    return replace(recording, data=np.column_stack([columns[c] for c in detector.channels]),
                   channels=detector.channels)


def evaluate_bundle(detector: Detector, manifest: Mapping[str, Any],
                    recordings: Sequence[Recording]) -> dict[str, Any]:
    """The stream replay (SPEC §3) of a released detector over ``recordings``, with the
    label, tolerance and maximum delay the job replayed with (the manifest's ``replay``)
    and the detector's own trigger: ``{label, recordings: [{name, group, events, hits,
    misses, false_alarms, delays_ms, detections, missed_events, false_alarm_detections}],
    totals}``. ``totals`` are :func:`summarise_replay`'s, so on a job's own test groups
    they equal its ``selected.test.stream``. ValueError if a recording lacks a channel or
    has another sample rate."""
    replay = manifest.get("replay") or {}
    label = replay.get("label")
    if label is None:
        raise ValueError("the bundle's manifest names no event label (replay.label)")
    rate = detector.sample_rate_hz
    outcomes = stream_replay(detector, [restricted(detector, r) for r in recordings], label,
                             tolerance=replay.get("tolerance", 0),
                             max_delay=replay.get("max_delay", 0))
    rows = [_recording_row(rec, outcome, label, rate)
            for rec, outcome in zip(recordings, outcomes, strict=True)]
    return {"label": label, "recordings": rows, "totals": summarise_replay(outcomes, rate)}


def _recording_row(rec: Recording, outcome: ReplayOutcome, label: str,
                   rate: float) -> dict[str, Any]:
    hits = sorted(outcome.hits.items())
    return {"name": rec.name, "group": rec.group, "events": int(rec.event_indices(label).size),
            "hits": len(hits), "misses": len(outcome.misses),
            "false_alarms": len(outcome.false_alarms),
            "delays_ms": [(s - e) * 1000.0 / rate for e, s in hits],
            "detections": list(outcome.detections), "missed_events": list(outcome.misses),
            "false_alarm_detections": list(outcome.false_alarms)}


def select_groups(recordings: Sequence[Recording], groups: Sequence[str]) -> list[Recording]:
    """The recordings of ``groups`` (all when empty), in their order; ValueError naming the
    groups no recording belongs to."""
    if not groups:
        return list(recordings)
    unknown = sorted(set(groups) - {r.group for r in recordings})
    if unknown:
        raise ValueError(f"no recording in groups {unknown}")
    return [r for r in recordings if r.group in set(groups)]
