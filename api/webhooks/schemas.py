"""Bodies of the webhook routes."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, ConfigDict


class SecretOut(BaseModel):
    """The workspace's webhook secret: shown in full only by the request that made it."""

    configured: bool
    created_at: datetime | None
    secret: str | None = None


class DeliveryOut(BaseModel):
    """One webhook: its target, where it is, and the last attempt's outcome."""

    model_config = ConfigDict(from_attributes=True)

    id: str
    job_id: str
    url: str
    status: str
    attempts: int
    next_attempt_at: datetime | None
    last_attempt_at: datetime | None
    last_status_code: int | None
    last_error: str | None
    delivered_at: datetime | None
    created_at: datetime
