"""Job use cases. Services flush but never commit: the request does.

Submitting validates the spec and builds the job's prepared data at once, so an unknown
event or an impossible split answers 422 before anything is stored; the prepared data goes
to the artifact store by content hash, and the job row is added with its first stage's
units (pending, not yet dispatched: the outbox). A job beyond the workspace's limit of
running jobs stays ``queued`` until one of them ends.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy.orm import Session

from api.datasets import repository as datasets
from api.db import FINAL_STATUSES, Job
from api.db.models import utcnow
from api.errors import Conflict, Unprocessable
from api.limits import check_job_units
from api.storage import ArtifactStore
from core.preparation import PreparedData
from core.recordings import RecordingError
from core.search import JobSpec, first_stage, stage_names

from . import repository
from .lifecycle import cancel, promote_queued
from .prepared import load_dataset, store_prepared
from .reducer import add_stage
from .schemas import JobCreate, JobOut, Progress, Timings, UnitCounts


def job_spec(body: JobCreate) -> JobSpec:
    """The spec of a submission; 422 naming ``settings`` or ``stage_settings`` if invalid."""
    from core.config import Settings
    from core.search import StageSettings

    for field, check in (("settings", lambda: Settings.from_dict(body.settings)),
                         ("stage_settings", lambda: StageSettings.from_dict(body.stage_settings))):
        try:
            check()
        except (TypeError, ValueError) as exc:
            raise Unprocessable(f"invalid {field}: {exc}", field=field) from None
    try:
        return JobSpec.create(body.event, procedure=body.procedure, profile=body.profile,
                              seed=body.seed, settings=body.settings,
                              stages=body.stage_settings)
    except (TypeError, ValueError) as exc:
        raise Unprocessable(f"invalid job spec: {exc}", field="settings") from None


@dataclass(frozen=True)
class Submission:
    """A validated submission: its spec, prepared data and the recordings' sha256."""

    spec: JobSpec
    data: PreparedData
    recordings: list[str]


def prepare(session: Session, store: ArtifactStore, workspace_id: str,
            body: JobCreate, max_units: int | None = None) -> Submission:
    """The spec and the prepared data of a submission (422 if the search cannot run, or
    when it could build more than ``max_units`` units: counted before anything is read)."""
    dataset = datasets.dataset(session, workspace_id, body.dataset_id)
    spec = job_spec(body)
    if max_units is not None:
        check_job_units(spec, len(dataset.channels or ()), max_units)
    try:
        recordings, shas = load_dataset(session, store, dataset)
    except RecordingError as exc:
        raise Unprocessable(f"the dataset cannot be trained on: {exc}",
                            field="dataset_id") from None
    if spec.event not in recordings.labels:
        raise Unprocessable(f"no event labelled {spec.event!r} in the dataset; its labels: "
                            f"{sorted(recordings.labels)}", field="event")
    try:
        data = PreparedData.build(recordings, spec.event, spec.settings, spec.seed)
    except ValueError as exc:
        raise Unprocessable(f"the dataset cannot be trained on: {exc}",
                            field="dataset_id") from None
    return Submission(spec, data, shas)


def default_model_name(event: str) -> str:
    """The event label made into a model name (``api.models.schemas.MODEL_NAME``)."""
    name = re.sub(r"[^A-Za-z0-9._-]+", "-", event).strip("-._")[:100]
    return name or "model"


def submit(session: Session, store: ArtifactStore, workspace_id: str, body: JobCreate,
           submission: Submission, max_running: int) -> Job:
    spec, data = submission.spec, submission.data
    first = first_stage(spec, data)
    prepared, samples = store_prepared(store, data)
    job = Job(workspace_id=workspace_id, dataset_id=body.dataset_id,
              model_name=body.model_name or default_model_name(spec.event), spec=spec.to_dict(),
              stage=first.name, stage_count=len(stage_names(spec)),
              prepared_sha256=prepared, samples_sha256=samples,
              recordings=submission.recordings, notify_url=body.notify_url)
    session.add(job)
    session.flush()
    add_stage(session, job, first)
    session.flush()
    promote_queued(session, max_running)
    return job


def cancel_job(session: Session, job: Job) -> Job:
    """Cancel under the job row's lock (409 if it has already ended, even just now)."""
    session.refresh(job, with_for_update=True)
    if job.status in FINAL_STATUSES:
        raise Conflict(f"the job has already {job.status}", status_of_job=job.status)
    return cancel(session, job)


def succeeded(job: Job, what: str) -> Job:
    """The job if it has succeeded; 409 naming its status otherwise."""
    if job.status != "succeeded":
        raise Conflict(f"the job is {job.status}; its {what} exists once it has succeeded",
                       status_of_job=job.status)
    return job


def final_record(session: Session, job: Job) -> dict:
    """The record of the job's final unit (the selected detector's parameters)."""
    from .reducer import history

    return history(session, job.id)["final"]["final"]


def render_report(store: ArtifactStore, job: Job, final: dict) -> str:
    """Render the job's HTML report into the store (no database work: seconds of plotting
    that the job itself does not wait for); returns its content address."""
    from core.report import job_report

    from .prepared import load_prepared

    with store.open(job.result_sha256) as handle:
        result = json.load(handle)
    html = job_report(result, final, load_prepared(store, job.prepared_sha256))
    return store.put_bytes(html.encode()).sha256


def views(session: Session, jobs: list[Job]) -> list[JobOut]:
    counts = repository.unit_counts(session, [j.id for j in jobs])
    return [_view(job, counts.get(job.id, {})) for job in jobs]


def eta_seconds(stage: dict, now: datetime) -> float | None:
    """The current stage's ETA from its unit counts (``schemas.Progress`` says how)."""
    done, left = stage.get("done", 0), stage.get("total", 0) - stage.get("done", 0)
    first = stage.get("first_started")
    if done == 0 or first is None:
        return None
    if left <= 0:
        return 0.0
    busy = stage["done_seconds"]
    wall = (now - first).total_seconds()
    at_once = max(1.0, busy / wall) if wall > 0 else 1.0
    return round(left * (busy / done) / at_once, 1)


def _view(job: Job, stages: dict[str, dict]) -> JobOut:
    current = stages.get(job.stage, {"total": 0, "done": 0})
    eta = eta_seconds(current, utcnow()) if job.status == "running" else None
    summed = {k: sum(s[k] for s in stages.values())
              for k in ("total", "done", "failed", "redelivered")}
    base = f"/v1/jobs/{job.id}"
    return JobOut(
        id=job.id, dataset_id=job.dataset_id, model_name=job.model_name, status=job.status,
        spec=job.spec, error=job.error, notify_url=job.notify_url,
        progress=Progress(stage=job.stage, stage_number=job.stage_number,
                          stages=job.stage_count, done=current["done"],
                          total=current["total"], eta_s=eta),
        units=UnitCounts(**summed),
        timings=Timings(created_at=job.created_at, started_at=job.started_at,
                        finished_at=job.finished_at, cancelled_at=job.cancelled_at),
        links={"self": base, "cancel": f"{base}/cancel", "results": f"{base}/results",
               "report": f"{base}/report"},
    )


class JobEvents:
    """What the executor wants to hear after a commit; the default hears nothing. The
    supervisor (``workers.runtime``) wakes on ``submitted`` and sends revocation hints on
    ``cancelled`` (the DB status is what stops units; revoking only saves deliveries)."""

    def submitted(self) -> None:
        """A job was committed: dispatch its units now rather than at the next tick."""

    def cancelled(self, unit_ids: list[str]) -> None:
        """A job was cancelled; ``unit_ids`` may still sit in the broker's queue."""


def delete_job(session: Session, job: Job) -> None:
    """Delete a finished job with its units and webhook deliveries (409 while it is
    queued or running, or while a model version it made exists: delete that first).
    Its stored results are swept once no row refers to them."""
    from sqlalchemy import select

    from api.db import Model, ModelVersion

    if job.status not in FINAL_STATUSES:
        raise Conflict(f"the job is {job.status}; only a finished job can be deleted "
                       f"(cancel it first: POST /v1/jobs/{job.id}/cancel)",
                       status_of_job=job.status)
    made = session.execute(select(Model.name, ModelVersion.version).join(
        Model, Model.id == ModelVersion.model_id).where(ModelVersion.job_id == job.id)).first()
    if made is not None:
        raise Conflict(f"version {made.version} of model {made.name!r} was made by this job; "
                       f"delete it first (DELETE /v1/models/{made.name}/versions/"
                       f"{made.version})", model=made.name, version=made.version)
    session.delete(job)
    session.flush()
