"""Request and response bodies of the dataset and recording routes."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, ConfigDict, Field, model_validator


class DatasetCreate(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={
        "examples": [{"name": "snap-switch-A", "channels": ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"],
                      "sample_rate_hz": 250}]})

    name: str = Field(min_length=1, max_length=200)
    channels: list[str] | None = Field(default=None, min_length=1)
    # a rate outside this range is a unit mistake (and 5e-324 Hz breaks every plot)
    sample_rate_hz: float | None = Field(default=None, ge=1e-3, le=1e9)


class DatasetOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: str
    name: str
    channels: list[str] | None
    sample_rate_hz: float | None
    created_at: datetime


class Event(BaseModel):
    label: str = Field(min_length=1, max_length=100)
    index: int = Field(ge=0)


class EventIn(BaseModel):
    """An event by sample ``index`` or by time ``t`` in seconds from the first sample."""

    model_config = ConfigDict(extra="forbid")

    label: str = Field(min_length=1, max_length=100)
    index: int | None = Field(default=None, ge=0)
    t: float | None = Field(default=None, ge=0, le=1e9)  # seconds (over 30 years)

    @model_validator(mode="after")
    def _one_position(self) -> EventIn:
        if (self.index is None) == (self.t is None):
            raise ValueError("an event gives exactly one of index and t")
        return self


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
    created_at: datetime


class RecordingPatch(BaseModel):
    model_config = ConfigDict(extra="forbid")

    group: str | None = Field(default=None, min_length=1, max_length=200)
    events: list[EventIn] | None = None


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
