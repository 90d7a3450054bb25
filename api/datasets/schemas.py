"""Request and response bodies of the dataset and recording routes."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

#: A JSON scalar kept as an attribute (string, number, boolean or null).
Scalar = str | int | float | bool | None


class DatasetCreate(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={
        "examples": [{"name": "snap-switch-A", "channels": ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"],
                      "sample_rate_hz": 250}]})

    name: str = Field(min_length=1, max_length=200)
    channels: list[str] | None = Field(default=None, min_length=1)
    # a rate outside this range is a unit mistake (and 5e-324 Hz breaks every plot)
    sample_rate_hz: float | None = Field(default=None, ge=1e-3, le=1e9)


class DatasetCounts(BaseModel):
    """What a dataset holds: recordings, distinct groups, events per label."""

    recordings: int = 0
    groups: int = 0
    events: dict[str, int] = Field(default_factory=dict)


class DatasetOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: str
    name: str
    channels: list[str] | None
    sample_rate_hz: float | None
    created_at: datetime
    counts: DatasetCounts = Field(default_factory=lambda: DatasetCounts())


class Event(BaseModel):
    """A stored event: its label, sample index and attributes (left out when none)."""

    label: str = Field(min_length=1, max_length=100)
    index: int = Field(ge=0)
    attributes: dict[str, Scalar] = Field(default_factory=dict, exclude_if=lambda v: not v)


class EventIn(BaseModel):
    """An event by sample ``index``, time ``t`` in seconds from the first sample, or both
    (within half a sample of each other); other keys are kept as its attributes."""

    model_config = ConfigDict(extra="allow", json_schema_extra={
        "examples": [{"label": "snap", "index": 612, "t": 2.448, "symbol": "N"}]})

    label: str = Field(min_length=1, max_length=100)
    index: int | None = None
    # seconds: from the first sample, or on the file's own clock (epoch stamps of ROS bags)
    t: float | None = Field(default=None, le=1e10)


class RecordingOut(BaseModel):
    model_config = ConfigDict(from_attributes=True, json_schema_extra={"examples": [{
        "id": "5b0c…", "dataset_id": "9f1e…", "group": "part03",
        "events": [{"label": "snap", "index": 612}], "n_samples": 1000,
        "channels": ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"], "sample_rate_hz": 250.0,
        "sha256": "…", "format": "csv", "original_name": "part03_rec2.csv",
        "created_at": "2026-12-14T00:00:00Z"}]})

    id: str
    dataset_id: str
    group: str
    events: list[Event]
    n_samples: int
    channels: list[str]
    sample_rate_hz: float
    sha256: str
    format: str
    original_name: str | None
    attributes: dict[str, Scalar] = Field(default_factory=dict)
    created_at: datetime


class RecordingPatch(BaseModel):
    """New labels, checked exactly as on upload (the events and attributes are read by
    the same parser as labels.json)."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={
        "examples": [{"group": "part03", "events": [{"label": "snap", "t": 2.448}],
                      "attributes": {"operator": "anna"}}]})

    group: str | None = None
    events: list[dict[str, Any]] | None = Field(
        default=None, description="events as in labels.json (see EventIn)")
    attributes: dict[str, Any] | None = None


class ImportOut(BaseModel):
    created: int
    existing: int
    recordings: list[RecordingOut]


class SamplesOut(BaseModel):
    """Samples of ``[start, stop)`` for a viewer. ``mode`` ``full``: every sample;
    ``minmax``: per screen bucket its minimum (at the bucket's first index) and maximum (at
    its middle index). ``values[c]`` is channel ``channels[c]`` at the indices ``x``."""

    recording_id: str
    start: int
    stop: int
    n_samples: int
    sample_rate_hz: float
    mode: str
    channels: list[str]
    x: list[int]
    values: list[list[float]]


class SuggestionOut(BaseModel):
    index: int
    t: float
    strength: float
    rank: int


class SuggestionsOut(BaseModel):
    """Suggested events of ``label``, strongest (rank 1) first; ``strength`` is the change
    of the standardised derivative (≈ 1 on quiet signal)."""

    recording_id: str
    label: str
    suggestions: list[SuggestionOut]
