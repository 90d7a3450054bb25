"""The one query every workspace-owned object goes through when fetched by id."""

from __future__ import annotations

from typing import TypeVar

from sqlalchemy import select
from sqlalchemy.orm import Session

from api.errors import NotFound

T = TypeVar("T")


def owned(session: Session, model: type[T], workspace_id: str, object_id: str,
          noun: str) -> T:
    """The workspace's ``model`` row ``object_id``; another workspace's answers exactly
    like a missing one (404, same words), so ids reveal nothing across workspaces."""
    found = session.scalar(select(model).where(model.id == object_id,
                                               model.workspace_id == workspace_id))
    if found is None:
        raise NotFound(f"no such {noun} in this workspace")
    return found
