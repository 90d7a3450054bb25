"""``POST /v1/models/{name}/versions/{version}/threshold`` (SPEC §5): a registered version at
another threshold, re-evaluated on its job's validation and test groups. It lives beside the
jobs because it reads the job's stored prepared data (the models package must not import the
jobs package: the jobs register versions)."""

from __future__ import annotations

import io

from fastapi import APIRouter
from sqlalchemy.orm import Session

from api import deps
from api.datasets.router import PROBLEM
from api.db import Job, Model, ModelVersion
from api.db.models import utcnow
from api.errors import Conflict, Unprocessable
from api.models import repository
from api.models.registry import locked_model
from api.models.router import ERRORS, ModelName
from api.models.schemas import ThresholdSet, VersionOut
from api.models.service import load_version, version_views
from api.storage import ArtifactStore
from core.bundle import read_test_vectors, write_bundle
from core.rethreshold import new_threshold, reevaluate, rethresholded

from .prepared import load_prepared

router = APIRouter(prefix="/v1", tags=["models"])


@router.post("/models/{name}/versions/{version}/threshold", response_model=VersionOut,
             status_code=201, responses={**ERRORS, 409: PROBLEM})
def rethreshold(name: ModelName, version: str, body: ThresholdSet, ws: deps.CurrentWorkspace,
                db: deps.DbSession, store: deps.Store):
    """A new version with the same parameters at another threshold: ``threshold``, or the
    point of the version's validation threshold curve meeting ``max_false_alarms_per_hour``
    (most hits, then least median delay). It is re-evaluated on the job's validation and
    test groups from the job's stored prepared data (so it works after the dataset was
    deleted; 409 if that data is gone); ``selected.parent_version`` and the bundle
    manifest's ``parent_version`` name the version it came from."""
    model = repository.model(db, ws.id, name)
    return rethreshold_version(db, store, model, repository.version(db, model, version),
                               body)


def rethreshold_version(session: Session, store: ArtifactStore, model: Model,
                        row: ModelVersion, body: ThresholdSet) -> VersionOut:
    """Version N+1 of ``model``: ``row``'s parameters at a new threshold, re-evaluated on
    its job's validation and test groups (the job's stored prepared data: the recordings
    as the job saw them, so deleting the dataset afterwards does not matter; 409 when the
    prepared data is gone). Its manifest and ``selected`` name the ``parent_version``."""
    if (body.threshold is None) == (body.max_false_alarms_per_hour is None):
        raise Unprocessable("give exactly one of threshold and max_false_alarms_per_hour",
                            field="threshold")
    try:
        threshold = new_threshold(row.selected, threshold=body.threshold,
                                  max_false_alarms_per_hour=body.max_false_alarms_per_hour)
    except ValueError as exc:
        raise Unprocessable(str(exc), field="max_false_alarms_per_hour") from None
    job = session.get(Job, row.job_id)
    try:
        if job is None:
            raise FileNotFoundError(row.job_id)
        data = load_prepared(store, job.prepared_sha256)
    except FileNotFoundError:
        raise Conflict("the job's prepared data is gone: this version cannot be "
                       "re-evaluated; train a new job instead") from None
    parent, manifest = load_version(store, row)
    detector = rethresholded(parent, threshold)
    figures = reevaluate(detector, data)
    with store.open(row.bundle_sha256) as handle:
        windows = read_test_vectors(handle.read())["windows"]
    locked = locked_model(session, model.workspace_id, model.name)
    locked.latest_version += 1
    number, created = locked.latest_version, utcnow()
    selected = {**row.selected, **figures, "decision_threshold": threshold,
                "parent_version": row.version}
    manifest = {**manifest, **figures, "parent_version": row.version,
                "model": {"name": model.name, "version": number},
                "created_at": created.strftime("%Y-%m-%dT%H:%M:%SZ")}
    bundle = write_bundle(detector, io.BytesIO(), manifest=manifest, test_windows=windows)
    blob = store.put_bytes(bundle)
    new = ModelVersion(model_id=model.id, workspace_id=model.workspace_id, version=number,
                       job_id=row.job_id, dataset_id=row.dataset_id, kind=row.kind,
                       selected=selected, lineage={**row.lineage, "parent_version": row.version},
                       bundle_sha256=blob.sha256, bundle_bytes=len(bundle), created_at=created)
    session.add(new)
    session.flush()
    return version_views(session, model, [new])[0]
