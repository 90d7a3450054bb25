"""Request and response bodies of the job routes (SPEC §5)."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from api.models.schemas import MODEL_NAME


class JobCreate(BaseModel):
    """A search to run: which dataset and event, which procedure and profile; ``settings``
    and ``stage_settings`` override the profile's (``core.config.Settings``,
    ``core.search.StageSettings``). ``model_name`` defaults to the event label."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={
        "examples": [{"dataset_id": "8d5c8a0e-4f7e-4d0c-9a53-2f1f0f3c2b11", "event": "snap",
                      "procedure": "staged", "profile": "quick", "model_name": "snap-A"}]})

    dataset_id: str = Field(min_length=1, max_length=36)
    event: str = Field(min_length=1, max_length=100)
    procedure: Literal["staged", "rnn"] = "staged"
    profile: Literal["quick", "standard", "paper"] = "standard"
    model_name: str | None = Field(default=None, pattern=MODEL_NAME)
    seed: int = Field(default=0, ge=0, le=2**32 - 1)
    settings: dict[str, Any] = Field(default_factory=dict)
    stage_settings: dict[str, Any] = Field(default_factory=dict)
    notify_url: str | None = Field(default=None, min_length=1, max_length=2048, description=(
        "POST {job_id, status, model} there when the job ends, signed with the "
        "workspace's webhook secret (X-Transient-Signature)"))


class Progress(BaseModel):
    """Where the job is: the current ``stage`` (number ``stage_number`` of ``stages``) and
    how many of its units are ``done`` out of ``total``. Later stages are built from the
    earlier ones' results, so the job's total is known only at the end.

    ``eta_s`` estimates the seconds until the current stage's units are all done: the
    units still to run × the mean run time of its done units ÷ how many ran at once so far
    (their summed run time over the stage's wall time since its first unit started, at
    least 1). It is null until one of the stage's units is done, and once the job ends."""

    stage: str
    stage_number: int
    stages: int
    done: int
    total: int
    eta_s: float | None = None


class UnitCounts(BaseModel):
    """All units so far: how many exist, are done, failed, and ran more than once."""

    total: int
    done: int
    failed: int
    redelivered: int


class Timings(BaseModel):
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    cancelled_at: datetime | None


class JobOut(BaseModel):
    id: str
    dataset_id: str | None = Field(description="None once the dataset was deleted")
    model_name: str
    status: Literal["queued", "running", "succeeded", "failed", "cancelled"]
    spec: dict[str, Any]
    progress: Progress
    units: UnitCounts
    timings: Timings
    error: str | None
    notify_url: str | None = None
    links: dict[str, str]
