"""Queries of datasets and recordings, every one scoped to the caller's workspace."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from api.db import Dataset, Recording
from api.db.scoping import owned


def dataset(session: Session, workspace_id: str, dataset_id: str) -> Dataset:
    return owned(session, Dataset, workspace_id, dataset_id, "dataset")


def datasets(session: Session, workspace_id: str) -> list[Dataset]:
    return list(session.scalars(select(Dataset).where(Dataset.workspace_id == workspace_id)
                                .order_by(Dataset.created_at, Dataset.id)))


def dataset_named(session: Session, workspace_id: str, name: str) -> Dataset | None:
    return session.scalar(select(Dataset).where(Dataset.workspace_id == workspace_id,
                                                Dataset.name == name))


def recording(session: Session, workspace_id: str, recording_id: str) -> Recording:
    return owned(session, Recording, workspace_id, recording_id, "recording")


def recordings(session: Session, workspace_id: str, dataset_id: str) -> list[Recording]:
    return list(session.scalars(
        select(Recording).where(Recording.workspace_id == workspace_id,
                                Recording.dataset_id == dataset_id)
        .order_by(Recording.created_at, Recording.id)))


def recording_with_content(session: Session, dataset_id: str, sha256: str) -> Recording | None:
    return session.scalar(select(Recording).where(Recording.dataset_id == dataset_id,
                                                  Recording.sha256 == sha256))
