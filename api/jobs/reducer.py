"""Moving a job on when the last unit of its stage lands: exactly one reducer wins.

Any worker that stores a record calls :func:`advance`. It reads the job's history without
a lock and computes the next stage (or the job's result and report) from it, then applies
that under the job row's lock only if the job is still at the same stage and the stage is
still complete: concurrent reducers of one stage compute the same thing (the plan is a pure
function of the records) and all but the first find the stage moved and apply nothing.
The supervisor calls it too, for a job whose reducer died between the two steps.
The report is not made here: it takes seconds and is rendered when first asked for
(:func:`api.jobs.service.report_html`).
"""

from __future__ import annotations

import json
from collections.abc import Callable

from sqlalchemy import func, insert, select, text
from sqlalchemy.orm import Session, sessionmaker

from api.db import Job, JobUnit, read_only, transaction
from api.db.models import utcnow
from api.models.registry import register_version
from api.storage import ArtifactStore
from api.webhooks.service import job_ended
from core.preparation import PreparedData
from core.runtime import measure_latency
from core.search import (
    JobSpec,
    Stage,
    assemble,
    detector_from_record,
    next_stage,
    stage_names,
)
from core.search.plan import History

LoadPrepared = Callable[[str], PreparedData]


def add_stage(session: Session, job: Job, stage: Stage) -> None:
    """The stage's units as pending rows (each one an outbox entry, not yet dispatched),
    in one bulk INSERT: no ORM object per unit, so the write lock is held for the insert
    alone (the unit count is bounded before: ``api.limits.check_job_units``)."""
    if stage.units:
        session.execute(insert(JobUnit), [
            {"job_id": job.id, "stage": stage.name, "seq": seq, "key": unit.key,
             "task": unit.task} for seq, unit in enumerate(stage.units)])
    job.stage = stage.name


def unfinished(session: Session, job_id: str, stage: str) -> int:
    return session.scalar(select(func.count()).where(
        JobUnit.job_id == job_id, JobUnit.stage == stage, JobUnit.status != "done"))


def history(session: Session, job_id: str) -> History:
    """Every record of the job: ``{stage: {key: record}}``, keys sorted."""
    out: History = {}
    rows = session.execute(select(JobUnit.stage, JobUnit.key, JobUnit.record)
                           .where(JobUnit.job_id == job_id, JobUnit.status == "done")
                           .order_by(JobUnit.stage, JobUnit.key))
    for stage, key, record in rows:
        out.setdefault(stage, {})[key] = record
    return out


def stage_seconds(session: Session, job_id: str) -> dict[str, float]:
    """Each stage's wall time: first unit started to last unit finished."""
    rows = session.execute(select(JobUnit.stage, func.min(JobUnit.started_at),
                                  func.max(JobUnit.finished_at))
                           .where(JobUnit.job_id == job_id).group_by(JobUnit.stage))
    return {stage: round((end - start).total_seconds(), 3) for stage, start, end in rows
            if start is not None and end is not None}


def advance(sessions: sessionmaker[Session], store: ArtifactStore, load: LoadPrepared,
            job_id: str) -> str | None:
    """Reduce the job's current stage if it is complete. Returns what was applied:
    the next stage's name, ``"succeeded"``, or None (not complete, or another won).

    After the last stage the job's detector is registered as the next version of its
    model in the same transaction that marks the job succeeded (``api.models.registry``).
    """
    with read_only(sessions) as session:
        job = session.get(Job, job_id)
        if job is None or job.status != "running" or unfinished(session, job_id, job.stage):
            return None
        stage, spec_dict, prepared = job.stage, job.spec, job.prepared_sha256
        records = history(session, job_id)
    spec, data = JobSpec.from_dict(spec_dict), load(prepared)
    following = next_stage(spec, data, records)
    result = latency = None
    if following is None:
        result = assemble(spec, data, records)
        latency = measure_latency(detector_from_record(records["final"]["final"]))
    with transaction(sessions) as session:
        if session.get_bind().dialect.name == "postgresql":
            # a worker's bookkeeping commits asynchronously; a stage transition or a
            # registered version must be durable once it is visible
            session.execute(text("SET LOCAL synchronous_commit = on"))
        job = session.scalars(select(Job).where(Job.id == job_id).with_for_update()).one()
        if job.status != "running" or job.stage != stage or unfinished(session, job_id, stage):
            return None
        if following is not None:
            add_stage(session, job, following)
            # an empty stage in between is passed over (core.search.next_stage)
            job.stage_number = stage_names(spec).index(following.name) + 1
            return following.name
        job.finished_at = utcnow()
        result["timings"] = {"stages_s": stage_seconds(session, job_id),
                             "total_s": round((job.finished_at - job.started_at)
                                              .total_seconds(), 3)}
        version = register_version(session, store, job, result, records["final"]["final"],
                                   data, latency)
        result["model"] = {"name": job.model_name, "version": version.version}
        job.result_sha256 = store.put_bytes(json.dumps(result, indent=1).encode()).sha256
        job.status = "succeeded"
        job_ended(session, job, result["model"])
        return "succeeded"

