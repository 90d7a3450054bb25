"""Model use cases: views, aliases, bundles and server-side detection. Services flush but
never commit: the request does."""

from __future__ import annotations

from pathlib import PurePosixPath

import numpy as np
from sqlalchemy.orm import Session

from api.datasets.service import as_problem, decode_fields, upload_suffix
from api.db import Model, ModelAlias, ModelVersion, Recording
from api.db.models import utcnow
from api.errors import Conflict, NotFound, Unprocessable
from api.storage import ArtifactStore
from api.uploads.multipart import UploadedFile
from core.bundle import read_bundle
from core.detection import detect_recording
from core.recordings import RecordingError, load_recording

from . import repository
from .schemas import AliasOut, DetectOut, ModelOut, VersionOut


def model_views(session: Session, models: list[Model]) -> list[ModelOut]:
    by_model: dict[str, dict[str, int]] = {}
    for alias in repository.aliases(session, [m.id for m in models]):
        by_model.setdefault(alias.model_id, {})[alias.alias] = alias.version
    return [ModelOut(name=m.name, latest_version=m.latest_version,
                     aliases=by_model.get(m.id, {}), created_at=m.created_at) for m in models]


def version_views(session: Session, model: Model, rows: list[ModelVersion]) -> list[VersionOut]:
    names: dict[int, list[str]] = {}
    for alias in repository.aliases(session, [model.id]):
        names.setdefault(alias.version, []).append(alias.alias)
    return [VersionOut(
        model=model.name, version=r.version, kind=r.kind, job_id=r.job_id,
        dataset_id=r.dataset_id, selected=r.selected, lineage=r.lineage,
        bundle={"sha256": r.bundle_sha256, "bytes": r.bundle_bytes,
                "href": f"/v1/models/{model.name}/versions/{r.version}/bundle"},
        aliases=names.get(r.version, []), created_at=r.created_at) for r in rows]


def set_alias(session: Session, model: Model, alias: str, version: int) -> AliasOut:
    """Point ``alias`` at an existing version (moving it if it pointed elsewhere)."""
    repository.version(session, model, str(version))  # 404 if there is no such version
    row = session.get(ModelAlias, (model.id, alias), with_for_update=True)
    if row is None:
        row = ModelAlias(model_id=model.id, alias=alias, version=version)
        session.add(row)
    row.version, row.updated_at = version, utcnow()
    session.flush()
    return AliasOut(model=model.name, alias=alias, version=version, updated_at=row.updated_at)


def bundle_file_name(model: Model, row: ModelVersion) -> str:
    """A safe download name: the model name is restricted to [A-Za-z0-9._-] already."""
    return f"{model.name}-v{row.version}.zip"


def detect(store: ArtifactStore, model: Model, row: ModelVersion, upload: UploadedFile,
           fields: dict[str, str]) -> DetectOut:
    """The version's detections on an uploaded recording (any upload format)."""
    topic = fields.get("topic") or None
    suffix = upload_suffix(upload, topic)
    name = PurePosixPath(upload.filename or "").name or f"upload{suffix}"
    if PurePosixPath(name).suffix.lower() != suffix:
        name = f"{name}{suffix}"
    detector, manifest = load_version(store, row)
    try:
        recording = load_recording(upload.temp_path, file=name, group="detect",
                                   events=decode_fields(fields).get("events"),
                                   sample_rate_hz=detector.sample_rate_hz, topic=topic)
    except RecordingError as exc:
        raise as_problem(exc) from None
    try:
        found = detect_recording(detector, manifest, recording)
    except ValueError as exc:
        raise Unprocessable(str(exc), field="file") from None
    return DetectOut(model=model.name, version=row.version, **found)


def load_version(store: ArtifactStore, row: ModelVersion):
    """The version's ``(detector, manifest)`` from its bundle."""
    with store.open(row.bundle_sha256) as handle:
        return read_bundle(handle.read())


def detect_stored(store: ArtifactStore, model: Model, row: ModelVersion,
                  recording: Recording, loaded=None) -> DetectOut:
    """The version's detections on a stored recording, classified against its events
    (what the recording page overlays and a comparison counts). Nothing is stored.
    ``loaded``: the version's ``load_version`` when it runs over many recordings."""
    from api.datasets.viewer import recording_array
    from core.recordings import Event
    from core.recordings import Recording as CoreRecording

    detector, manifest = loaded or load_version(store, row)
    core = CoreRecording(recording.original_name or recording.id,
                         np.asarray(recording_array(store, recording)),
                         tuple(recording.channels), recording.sample_rate_hz, recording.group,
                         tuple(Event(e["label"], e["index"]) for e in recording.events))
    try:
        found = detect_recording(detector, manifest, core)
    except ValueError as exc:
        raise Unprocessable(str(exc), field="recording") from None
    return DetectOut(model=model.name, version=row.version, **found)


def delete_version(session: Session, model: Model, row: ModelVersion) -> None:
    """Delete a version (409 while an alias points at it); its bundle is swept once no
    row refers to it. The numbering goes on: a later version never reuses the number."""
    pointing = sorted(a.alias for a in repository.aliases(session, [model.id])
                      if a.version == row.version)
    if pointing:
        raise Conflict(f"alias(es) {', '.join(pointing)} point at version {row.version}; "
                       f"move or delete them first (DELETE /v1/models/{model.name}/aliases/"
                       f"{pointing[0]})", aliases=pointing)
    session.delete(row)
    session.flush()


def delete_alias(session: Session, model: Model, alias: str) -> None:
    """Delete an alias (404 if the model has none of that name)."""
    row = session.get(ModelAlias, (model.id, alias))
    if row is None:
        raise NotFound(f"model {model.name!r} has no alias {alias!r}")
    session.delete(row)
    session.flush()
