"""Registering a succeeded job's detector as the next version of its model.

Called inside the reducer's transaction that marks the job succeeded, so a version exists
exactly when its job has succeeded. The model row is created if missing (an insert that
ignores a concurrent twin) and then locked: the version number is ``latest_version + 1``
under that lock, so two jobs finishing at the same moment get N+1 and N+2. The bundle is
built by ``core`` (SPEC §4) once, here, and stored by content hash: every download is the
same bytes.
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.dialects.postgresql import insert as pg_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.orm import Session

from api.db import Job, Model, ModelVersion
from api.db.models import new_id, utcnow
from api.storage import ArtifactStore
from core.bundle import write_bundle
from core.preparation import PreparedData
from core.release import release_manifest
from core.search import detector_from_record


def locked_model(session: Session, workspace_id: str, name: str) -> Model:
    """The workspace's model ``name``, created if missing, locked for this transaction."""
    insert = pg_insert if session.get_bind().dialect.name == "postgresql" else sqlite_insert
    session.execute(insert(Model).values(id=new_id(), workspace_id=workspace_id, name=name,
                                         latest_version=0, created_at=utcnow())
                    .on_conflict_do_nothing(index_elements=["workspace_id", "name"]))
    return session.scalars(select(Model).where(Model.workspace_id == workspace_id,
                                               Model.name == name)
                           .with_for_update().execution_options(populate_existing=True)).one()


def register_version(session: Session, store: ArtifactStore, job: Job, result: dict[str, Any],
                     final: dict[str, Any], data: PreparedData,
                     latency: dict[str, Any]) -> ModelVersion:
    """Version N+1 of ``job.model_name`` with its lineage, metrics and stored bundle."""
    model = locked_model(session, job.workspace_id, job.model_name)
    model.latest_version += 1
    number = model.latest_version
    created = job.finished_at or utcnow()
    manifest = release_manifest(
        result, data, created_at=created.strftime("%Y-%m-%dT%H:%M:%SZ"),
        recordings=job.recordings, dataset_id=job.dataset_id, job_id=job.id,
        model={"name": model.name, "version": number}, latency=latency)
    bundle = write_bundle(detector_from_record(final), io.BytesIO(), manifest=manifest,
                          test_windows=np.asarray(final["test_windows"]))
    blob = store.put_bytes(bundle)
    row = ModelVersion(model_id=model.id, workspace_id=job.workspace_id, version=number,
                       job_id=job.id, dataset_id=job.dataset_id,
                       kind=result["selected"]["kind"], selected=result["selected"],
                       lineage=manifest["provenance"], bundle_sha256=blob.sha256,
                       bundle_bytes=len(bundle), created_at=created)
    session.add(row)
    session.flush()
    return row
