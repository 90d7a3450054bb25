"""Queries of datasets and recordings, every one scoped to the caller's workspace."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from api.db import Dataset, Recording
from api.errors import NotFound


def dataset(session: Session, workspace_id: str, dataset_id: str) -> Dataset:
    """The workspace's dataset; another workspace's answers exactly like a missing one."""
    found = session.scalar(select(Dataset).where(Dataset.id == dataset_id,
                                                 Dataset.workspace_id == workspace_id))
    if found is None:
        raise NotFound("no such dataset in this workspace")
    return found


def datasets(session: Session, workspace_id: str) -> list[Dataset]:
    return list(session.scalars(select(Dataset).where(Dataset.workspace_id == workspace_id)
                                .order_by(Dataset.created_at, Dataset.id)))


def dataset_named(session: Session, workspace_id: str, name: str) -> Dataset | None:
    return session.scalar(select(Dataset).where(Dataset.workspace_id == workspace_id,
                                                Dataset.name == name))


def recording(session: Session, workspace_id: str, recording_id: str) -> Recording:
    found = session.scalar(select(Recording).where(Recording.id == recording_id,
                                                   Recording.workspace_id == workspace_id))
    if found is None:
        raise NotFound("no such recording in this workspace")
    return found


def recordings(session: Session, workspace_id: str, dataset_id: str) -> list[Recording]:
    return list(session.scalars(
        select(Recording).where(Recording.workspace_id == workspace_id,
                                Recording.dataset_id == dataset_id)
        .order_by(Recording.created_at, Recording.id)))


def recording_with_content(session: Session, dataset_id: str, sha256: str) -> Recording | None:
    return session.scalar(select(Recording).where(Recording.dataset_id == dataset_id,
                                                  Recording.sha256 == sha256))
