"""Request and response bodies of the model routes (SPEC §5)."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

ALIAS = r"^[A-Za-z][A-Za-z0-9._-]{0,99}$"
#: a registered model's name (a job's ``model_name``, the event label by default)
MODEL_NAME = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$"


class AliasSet(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"version": 3}]})

    version: int = Field(ge=1, le=2**31 - 1)


class AliasOut(BaseModel):
    model: str
    alias: str
    version: int
    updated_at: datetime


class VersionOut(BaseModel):
    """One immutable version: what was selected, how it validated, where it came from."""

    model: str
    version: int
    kind: str
    job_id: str
    dataset_id: str
    selected: dict[str, Any]
    lineage: dict[str, Any]
    bundle: dict[str, Any]
    aliases: list[str]
    created_at: datetime


class ModelOut(BaseModel):
    name: str
    latest_version: int
    aliases: dict[str, int]
    created_at: datetime


class Detection(BaseModel):
    index: int
    t: float
    score: float


class DetectOut(BaseModel):
    """Where the detector fires on the uploaded recording; with events in the upload, the
    stream-replay outcome too: the detections that are false alarms (the others are hits),
    the events missed, the totals (hits, false alarms, misses, delays; SPEC §3) and the same
    for the threshold baseline, with the ms the detector saved."""

    model: str
    version: int
    samples: int
    detections: list[Detection]
    false_alarms: list[int] | None = None
    missed: list[int] | None = None
    stream: dict[str, Any] | None
    threshold_baseline: dict[str, Any] | None


class EvaluateIn(BaseModel):
    """A dataset of the caller's workspace to replay the version over, optionally only
    some of its groups (default: every recording)."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={
        "examples": [{"dataset_id": "4f0c…", "groups": ["part-05", "part-06"]}]})

    dataset_id: str = Field(min_length=1, max_length=36)
    groups: list[Annotated[str, Field(min_length=1, max_length=200)]] | None = Field(
        None, min_length=1, max_length=10_000)


class EvaluatedRecording(BaseModel):
    """One recording's stream replay: counts, each hit's delay (ms, in event order), every
    detection sample, the events missed and the detections that are false alarms."""

    name: str
    group: str
    events: int
    hits: int
    misses: int
    false_alarms: int
    delays_ms: list[float]
    detections: list[int]
    missed_events: list[int]
    false_alarm_detections: list[int]


class ReplayTotals(BaseModel):
    """The totals of a stream replay (SPEC §3), as in a job result's ``stream``."""

    recordings: int
    hits: int
    false_alarms: int
    misses: int
    delay_ms_median: float | None
    delay_ms_max: float | None


class EvaluateOut(BaseModel):
    """The version replayed over the dataset's recordings with its own trigger and the
    label, tolerance and maximum delay of its job: per recording and in total."""

    model: str
    version: int
    dataset_id: str
    label: str
    recordings: list[EvaluatedRecording]
    totals: ReplayTotals


class ThresholdSet(BaseModel):
    """A new operating point for a version: a ``threshold``, or a false-alarm budget that
    picks the threshold on the version's validation threshold curve. Exactly one."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, json_schema_extra={
        "examples": [{"threshold": 0.25}, {"max_false_alarms_per_hour": 2.0}]})

    threshold: float | None = Field(default=None, ge=-1e12, le=1e12)
    max_false_alarms_per_hour: float | None = Field(default=None, ge=0, le=1e12)
