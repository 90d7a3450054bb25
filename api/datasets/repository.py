"""Queries of datasets and recordings, every one scoped to the caller's workspace."""

from __future__ import annotations

from sqlalchemy import and_, or_, select
from sqlalchemy.orm import Session

from api.db import Dataset, Job, Recording
from api.db.scoping import owned
from api.errors import Unprocessable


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


def summaries(session: Session, workspace_id: str,
              dataset_id: str | None = None) -> dict[str, dict]:
    """Per dataset: how many recordings and groups, and events per label."""
    query = select(Recording.dataset_id, Recording.group, Recording.events).where(
        Recording.workspace_id == workspace_id)
    if dataset_id is not None:
        query = query.where(Recording.dataset_id == dataset_id)
    out: dict[str, dict] = {}
    groups: dict[str, set[str]] = {}
    for ds, group, events in session.execute(query):
        entry = out.setdefault(ds, {"recordings": 0, "groups": 0, "events": {}})
        entry["recordings"] += 1
        groups.setdefault(ds, set()).add(group)
        for event in events:
            entry["events"][event["label"]] = entry["events"].get(event["label"], 0) + 1
    for ds, entry in out.items():
        entry["groups"] = len(groups[ds])
        entry["events"] = dict(sorted(entry["events"].items()))
    return out


def recordings_page(session: Session, workspace_id: str, dataset_id: str, *, limit: int,
                    cursor: str | None) -> tuple[list[Recording], str | None]:
    """Up to ``limit`` recordings in upload order after the recording ``cursor`` (an id of
    this dataset), and the cursor of the next page (None on the last)."""
    query = select(Recording).where(Recording.workspace_id == workspace_id,
                                    Recording.dataset_id == dataset_id)
    if cursor is not None:
        after = session.scalar(query.where(Recording.id == cursor))
        if after is None:
            raise Unprocessable("cursor is not a recording of this dataset; pass the "
                                "X-Next-Cursor of the previous page", field="cursor")
        query = query.where(or_(Recording.created_at > after.created_at,
                                and_(Recording.created_at == after.created_at,
                                     Recording.id > after.id)))
    rows = list(session.scalars(query.order_by(Recording.created_at, Recording.id)
                                .limit(limit + 1)))
    return rows[:limit], (rows[limit - 1].id if len(rows) > limit else None)


def active_jobs(session: Session, workspace_id: str, dataset_id: str) -> list[Job]:
    """The queued or running jobs of the dataset."""
    return list(session.scalars(select(Job).where(
        Job.workspace_id == workspace_id, Job.dataset_id == dataset_id,
        Job.status.in_(("queued", "running"))).order_by(Job.created_at)))
