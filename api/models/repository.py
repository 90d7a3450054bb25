"""Queries of models, versions and aliases, every one scoped to the caller's workspace."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from api.db import Model, ModelAlias, ModelVersion
from api.errors import NotFound

#: versions are 32-bit integers in the database (a larger number names no version)
MAX_VERSION = 2**31 - 1


def model(session: Session, workspace_id: str, name: str) -> Model:
    found = session.scalar(select(Model).where(Model.workspace_id == workspace_id,
                                               Model.name == name))
    if found is None:
        raise NotFound("no such model in this workspace")
    return found


def models(session: Session, workspace_id: str) -> list[Model]:
    return list(session.scalars(select(Model).where(Model.workspace_id == workspace_id)
                                .order_by(Model.name)))


def versions(session: Session, model_id: str) -> list[ModelVersion]:
    return list(session.scalars(select(ModelVersion).where(ModelVersion.model_id == model_id)
                                .order_by(ModelVersion.version.desc())))


def aliases(session: Session, model_ids: list[str]) -> list[ModelAlias]:
    if not model_ids:
        return []
    return list(session.scalars(select(ModelAlias).where(ModelAlias.model_id.in_(model_ids))
                                .order_by(ModelAlias.alias)))


def version(session: Session, found: Model, ref: str) -> ModelVersion:
    """Version ``ref`` of the model: a number, or an alias naming one."""
    # ASCII digits only: int() also reads "١" and "𝟙" as 1 and str.isdigit admits "²"
    number: int | None = int(ref) if ref.isascii() and ref.isdigit() else None
    if number is not None and number > MAX_VERSION:
        number = None  # beyond any stored version (and the database's integers)
    if number is None:
        alias = session.get(ModelAlias, (found.id, ref))
        number = alias.version if alias is not None else None
    row = None if number is None else session.scalar(
        select(ModelVersion).where(ModelVersion.model_id == found.id,
                                   ModelVersion.version == number))
    if row is None:
        raise NotFound(f"model {found.name!r} has no version or alias {ref!r}")
    return row
