"""Bodies of the key routes (``api.keys_router``); the client reads them too."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel


class KeyOut(BaseModel):
    """One API key: its public prefix (``tr_<prefix>_…``), when it was made and revoked.
    ``key`` is the whole key, only in the answer that created it."""

    prefix: str
    created_at: datetime
    revoked_at: datetime | None
    key: str | None = None
