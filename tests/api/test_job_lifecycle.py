"""The lifecycle of a job's units, called directly on real SQLite and PostgreSQL databases.

Jobs are created through the HTTP route (a real dataset imported from the folder format);
everything else calls ``api.jobs.lifecycle`` and ``api.jobs.reducer`` in short
transactions, as the workers and the supervisor do. Leases are a fraction of a second, so
expiring one costs a short sleep.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import timedelta

import pytest
from sqlalchemy import func, select, update
from sqlalchemy.orm import Session, sessionmaker

from api.db import Job, JobUnit, in_transaction, read_only
from api.db.models import utcnow
from api.jobs import lifecycle
from api.jobs.prepared import PreparedCache
from api.jobs.reducer import advance, history
from core.search import JobSpec, Unit, next_stage, run_unit
from tests.api.test_jobs import (
    import_folder,
    running_service,
    snap_folder,  # noqa: F401 (a fixture)
    submit,
    unit_runner,
)


@dataclass
class Env:
    app: object
    client: object
    auth_a: dict
    auth_b: dict
    dataset_a: str
    dataset_b: str

    @property
    def sessions(self) -> sessionmaker[Session]:
        return self.app.state.sessions

    def job(self, auth: dict | None = None) -> str:
        """A new quick staged job (its first stage, ``channels``, has pending units)."""
        auth = auth or self.auth_a
        response = submit(self.client, auth,
                          self.dataset_a if auth is self.auth_a else self.dataset_b)
        assert response.status_code == 202, response.text
        return response.json()["id"]

    def tx(self, work):
        return in_transaction(self.sessions, work)

    def claim(self, *, lease_s: float = 30.0, max_deliveries: int = 3,
              unit_id: str | None = None, worker: str = "w1") -> lifecycle.Claim | None:
        return self.tx(lambda s: lifecycle.claim(s, worker=worker, lease_s=lease_s,
                                                 max_deliveries=max_deliveries,
                                                 unit_id=unit_id))

    def read(self, work):
        """``work(session)`` in a read-only transaction; loaded rows stay readable after."""
        with read_only(self.sessions) as s:
            out = work(s)
            s.expunge_all()  # the rollback would expire them
            return out

    def unit(self, unit_id: str) -> JobUnit:
        return self.read(lambda s: s.get(JobUnit, unit_id))

    def job_row(self, job_id: str) -> Job:
        return self.read(lambda s: s.get(Job, job_id))

    def units(self, job_id: str) -> list[JobUnit]:
        return self.read(lambda s: list(s.scalars(
            select(JobUnit).where(JobUnit.job_id == job_id)
            .order_by(JobUnit.stage, JobUnit.seq))))


@contextmanager
def _env(database_url, tmp_path, folder, **settings) -> Iterator[Env]:
    with running_service(database_url, tmp_path, **settings) as (app, client, a, b):
        yield Env(app, client, a, b, import_folder(client, a, folder),
                  import_folder(client, b, folder))


@pytest.fixture
def env(database_url, tmp_path, snap_folder):  # noqa: F811
    with _env(database_url, tmp_path, snap_folder) as env:
        yield env


@pytest.fixture
def env_one_running(database_url, tmp_path, snap_folder):  # noqa: F811
    """Like ``env`` with ``max_running_jobs=1``."""
    with _env(database_url, tmp_path, snap_folder, max_running_jobs=1) as env:
        yield env


def wait_past(lease_until) -> None:
    """Sleep until ``lease_until`` (an aware datetime) has passed."""
    left = (lease_until - utcnow()).total_seconds()
    time.sleep(max(left, 0) + 0.02)


def duplicated_keys(env: Env, job_id: str) -> list:
    return env.read(lambda s: list(s.execute(
        select(JobUnit.stage, JobUnit.key, func.count()).where(JobUnit.job_id == job_id)
        .group_by(JobUnit.stage, JobUnit.key).having(func.count() > 1))))


# -- claim and record ------------------------------------------------------------------
def test_a_record_is_stored_once_and_a_second_one_changes_nothing(env):
    job_id = env.job()
    claim = env.claim()
    assert claim is not None and claim.job_id == job_id and claim.stage == "channels"
    assert claim.deliveries == 1 and claim.spec["event"] == "snap"
    held = env.unit(claim.unit_id)
    assert held.status == "running" and held.token == claim.token and held.worker == "w1"
    assert held.lease_until > utcnow() + timedelta(seconds=20)

    total = env.tx(lambda s: s.scalar(select(func.count()).where(
        JobUnit.job_id == job_id, JobUnit.stage == "channels")))
    # the stage's units still unfinished after this one, then "already recorded"
    assert env.tx(lambda s: lifecycle.record(s, claim, {"cost": 1.0, "costs": [1.0]},
                                             0.5)) == total - 1
    assert env.tx(lambda s: lifecycle.record(s, claim, {"cost": 9.0}, 7.0)) == -1
    stored = env.unit(claim.unit_id)
    assert stored.status == "done" and stored.record == {"cost": 1.0, "costs": [1.0]}
    assert stored.seconds == 0.5 and stored.token is None and stored.lease_until is None
    assert stored.finished_at >= stored.started_at
    # a done unit is not claimed again, even by its id; the next claim is another unit
    assert env.claim(unit_id=claim.unit_id) is None
    following = env.claim()
    assert following is not None and following.unit_id != claim.unit_id
    assert duplicated_keys(env, job_id) == []
    assert env.tx(lambda s: lifecycle.renew(s, following, 30.0))


def test_an_expired_lease_makes_the_unit_claimable_again_as_a_new_delivery(env):
    job_id = env.job()
    first = env.claim(lease_s=0.3)
    assert first is not None
    # the broker handed it out: the outbox entry is marked
    env.tx(lambda s: s.execute(update(JobUnit).where(JobUnit.id == first.unit_id)
                               .values(dispatched_at=utcnow())))
    assert env.claim(unit_id=first.unit_id, worker="w2") is None  # held under its lease
    assert env.tx(lambda s: lifecycle.release_expired(s, 3)) == (0, 0)
    assert env.unit(first.unit_id).status == "running"

    wait_past(env.unit(first.unit_id).lease_until)
    assert env.tx(lambda s: lifecycle.release_expired(s, 3)) == (1, 0)
    released = env.unit(first.unit_id)
    assert released.status == "pending" and released.dispatched_at is None
    assert released.token is None and released.lease_until is None
    assert [u.id for u in env.tx(lambda s: lifecycle.to_dispatch(s))].count(first.unit_id) == 1

    second = env.claim(unit_id=first.unit_id, worker="w2")
    assert second is not None and second.deliveries == 2 and second.token != first.token
    assert env.unit(first.unit_id).deliveries == 2
    assert not env.tx(lambda s: lifecycle.renew(s, first, 30.0))  # the old claim lost it
    assert env.tx(lambda s: lifecycle.renew(s, second, 30.0))
    view = env.client.get(f"/v1/jobs/{job_id}", headers=env.auth_a).json()
    assert view["units"]["redelivered"] == 1 and view["status"] == "running"


def test_a_unit_handed_back_on_shutdown_is_pending_at_once_with_its_delivery_refunded(env):
    env.job()
    first = env.claim()
    env.tx(lambda s: s.execute(update(JobUnit).where(JobUnit.id == first.unit_id)
                               .values(dispatched_at=utcnow())))
    assert env.tx(lambda s: lifecycle.release(s, first)) is True
    unit = env.unit(first.unit_id)
    assert (unit.status, unit.token, unit.lease_until, unit.dispatched_at, unit.deliveries) \
        == ("pending", None, None, None, 0)  # claimable now, back in the outbox
    assert env.tx(lambda s: lifecycle.release(s, first)) is False  # only once

    second = env.claim(unit_id=first.unit_id, worker="w2")
    assert second.deliveries == 1  # the shutdown did not count
    assert env.tx(lambda s: lifecycle.release(s, first)) is False  # a stale token: no
    assert env.unit(first.unit_id).token == second.token
    # at the time limit the delivery counts (refund=False)
    assert env.tx(lambda s: lifecycle.release(s, second, refund=False)) is True
    assert env.unit(first.unit_id).deliveries == 1
    # a recorded unit stays recorded
    third = env.claim(unit_id=first.unit_id)
    env.tx(lambda s: lifecycle.record(s, third, {"cost": 1.0}, 0.1))
    assert env.tx(lambda s: lifecycle.release(s, third)) is False
    assert env.unit(first.unit_id).status == "done"


@pytest.mark.parametrize("found_by", ["sweep", "claim"])
def test_a_unit_at_the_delivery_cap_fails_and_its_job_with_it(env, found_by):
    job_id = env.job()
    first = env.claim(lease_s=0.05, max_deliveries=2)
    wait_past(env.unit(first.unit_id).lease_until)
    second = env.claim(lease_s=0.05, max_deliveries=2, unit_id=first.unit_id, worker="w2")
    assert second is not None and second.deliveries == 2
    wait_past(env.unit(first.unit_id).lease_until)
    if found_by == "sweep":
        assert env.tx(lambda s: lifecycle.release_expired(s, 2)) == (0, 1)
    else:
        assert env.claim(max_deliveries=2, unit_id=first.unit_id, worker="w3") is None
    unit = env.unit(first.unit_id)
    assert unit.status == "failed" and unit.deliveries == 2
    assert "delivered 2 times" in unit.error and "delivery cap is 2" in unit.error

    assert env.tx(lifecycle.fail_jobs_of_failed_units) == [job_id]
    assert env.tx(lifecycle.fail_jobs_of_failed_units) == []
    job = env.job_row(job_id)
    assert job.status == "failed" and "delivery cap" in job.error and job.finished_at
    assert env.claim(max_deliveries=2) is None  # its other units are never claimed
    assert env.tx(lambda s: lifecycle.to_dispatch(s)) == []
    view = env.client.get(f"/v1/jobs/{job_id}", headers=env.auth_a).json()
    assert view["status"] == "failed" and "delivery cap" in view["error"]
    assert view["units"]["failed"] == 1


def test_an_exception_in_a_unit_fails_its_job_at_once(env):
    job_id = env.job()
    claim = env.claim()
    reason = "unit channels:x raised ValueError: boom"
    env.tx(lambda s: lifecycle.fail_claim(s, claim, reason))
    job, unit = env.job_row(job_id), env.unit(claim.unit_id)
    assert job.status == "failed" and job.error == reason and job.finished_at
    assert unit.status == "failed" and unit.error == reason and unit.lease_until is None
    assert unit.deliveries == 1  # not redelivered
    assert env.claim() is None


def test_the_runner_fails_the_job_when_a_unit_raises(env):
    job_id = env.job()
    env.tx(lambda s: s.execute(update(JobUnit).where(JobUnit.job_id == job_id)
                               .values(task={"not": "a task"})))
    with unit_runner(env.app.state.settings) as runner:
        assert runner.execute() is True
        assert runner.execute() is False
    job = env.job_row(job_id)
    assert job.status == "failed" and job.error.startswith("unit channels:")
    assert " raised " in job.error
    assert sum(u.status == "failed" for u in env.units(job_id)) == 1


# -- cancel ------------------------------------------------------------------------------
def test_no_unit_starts_after_a_cancel_has_committed(env):
    job_id = env.job()
    claimed: list[lifecycle.Claim] = []
    first = threading.Event()
    errors: list[BaseException] = []

    def claimer() -> None:
        try:
            while (c := env.claim(worker="claimer")) is not None:
                claimed.append(c)
                first.set()
        except BaseException as exc:
            errors.append(exc)
        finally:
            first.set()

    thread = threading.Thread(target=claimer)
    thread.start()
    assert first.wait(30)
    env.tx(lambda s: lifecycle.cancel(s, s.get(Job, job_id)))
    thread.join(30)
    assert not thread.is_alive() and errors == []
    assert claimed  # at least the first claim came before the cancel

    assert env.claim() is None
    assert all(not env.tx(lambda s, c=c: lifecycle.renew(s, c, 30.0)) for c in claimed)
    job = env.job_row(job_id)
    assert job.status == "cancelled" and job.cancelled_at == job.finished_at
    started = [u.started_at for u in env.units(job_id) if u.started_at is not None]
    assert len(started) == len(claimed)
    assert all(job.cancelled_at >= t for t in started)
    assert env.tx(lambda s: lifecycle.to_dispatch(s)) == []
    # cancelling a final job leaves it as it is
    again = env.tx(lambda s: lifecycle.cancel(s, s.get(Job, job_id)))
    assert again.status == "cancelled" and again.cancelled_at == job.cancelled_at


def test_a_queued_job_can_be_cancelled_and_is_never_started(env_one_running):
    env = env_one_running
    running, queued = env.job(), env.job()
    assert env.job_row(queued).status == "queued"
    env.tx(lambda s: lifecycle.cancel(s, s.get(Job, queued)))
    env.tx(lambda s: lifecycle.cancel(s, s.get(Job, running)))
    assert env.tx(lambda s: lifecycle.promote_queued(s, 1)) == []
    job = env.job_row(queued)
    assert job.status == "cancelled" and job.started_at is None and job.cancelled_at
    assert env.claim() is None


# -- the reducer ---------------------------------------------------------------------------
def test_exactly_one_of_concurrent_reducers_applies_the_next_stage(env):
    job_id = env.job()
    store = env.app.state.store
    cache = PreparedCache(store)
    claims = []
    while (c := env.claim()) is not None:
        claims.append(c)
    assert {c.stage for c in claims} == {"channels"} and len(claims) > 1
    spec = JobSpec.from_dict(claims[0].spec)
    data = cache.get(claims[0].prepared_sha256)
    records = {c.unit_id: run_unit(spec, data, Unit.from_dict(c.unit)) for c in claims}
    for c in claims[:-1]:
        assert env.tx(lambda s, c=c: lifecycle.record(s, c, records[c.unit_id], 0.1)) >= 1
    # one unit is still running: the stage is not complete
    assert advance(env.sessions, store, cache.get, job_id) is None
    last = claims[-1]
    assert env.tx(lambda s: lifecycle.record(s, last, records[last.unit_id], 0.1)) == 0

    barrier = threading.Barrier(4)
    results: list = []

    def reduce() -> None:
        try:
            barrier.wait(30)
            results.append(advance(env.sessions, store, PreparedCache(store).get, job_id))
        except BaseException as exc:
            results.append(exc)

    threads = [threading.Thread(target=reduce) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert len(results) == 4 and results.count("npost") == 1 and results.count(None) == 3, \
        results

    expected = next_stage(spec, data, env.read(lambda s: history(s, job_id)))
    assert expected.name == "npost"
    job = env.job_row(job_id)
    assert (job.status, job.stage, job.stage_number) == ("running", "npost", 2)
    units = [u for u in env.units(job_id) if u.stage == "npost"]
    assert sorted(u.key for u in units) == sorted(u.key for u in expected.units)
    assert len({u.key for u in units}) == len(expected.units)
    assert all(u.status == "pending" and u.dispatched_at is None for u in units)
    assert duplicated_keys(env, job_id) == []
    assert advance(env.sessions, store, cache.get, job_id) is None  # nothing more to do
    assert env.claim().stage == "npost"


# -- the supervisor's sweeps ---------------------------------------------------------------
def test_promote_queued_starts_the_oldest_jobs_while_each_workspace_has_room(
        env_one_running):
    env = env_one_running
    a1, a2, a3 = env.job(), env.job(), env.job()
    b1, b2 = env.job(env.auth_b), env.job(env.auth_b)
    status = lambda *ids: [env.job_row(i).status for i in ids]  # noqa: E731
    assert status(a1, a2, a3, b1, b2) == ["running", "queued", "queued", "running", "queued"]
    # a queued job's units are not claimable
    assert {env.claim(worker=f"w{k}").job_id for k in range(2)} <= {a1, b1}

    assert env.tx(lambda s: lifecycle.promote_queued(s, 1)) == []
    assert sorted(env.tx(lambda s: lifecycle.promote_queued(s, 2))) == sorted([a2, b2])
    assert status(a1, a2, a3, b1, b2) == ["running", "running", "queued", "running",
                                          "running"]
    assert env.job_row(a2).started_at is not None and env.job_row(a3).started_at is None
    assert env.tx(lambda s: lifecycle.promote_queued(s, 2)) == []

    env.tx(lambda s: lifecycle.cancel(s, s.get(Job, a1)))
    assert env.tx(lambda s: lifecycle.promote_queued(s, 2)) == [a3]
    assert status(a1, a2, a3) == ["cancelled", "running", "running"]


def test_the_outbox_lists_pending_units_of_running_jobs_until_dispatched(env_one_running):
    env = env_one_running
    running, queued = env.job(), env.job()
    assert env.job_row(queued).status == "queued"
    outbox = env.tx(lambda s: lifecycle.to_dispatch(s))
    assert outbox and {u.job_id for u in outbox} == {running}
    assert [u.seq for u in outbox] == sorted(u.seq for u in outbox)
    ids = [u.id for u in outbox]
    env.tx(lambda s: s.execute(update(JobUnit).where(JobUnit.id.in_(ids))
                               .values(dispatched_at=utcnow())))
    assert env.tx(lambda s: lifecycle.to_dispatch(s)) == []
    assert env.tx(lambda s: lifecycle.stale_dispatched(s, 30.0)) == []
    time.sleep(0.1)
    stale = env.tx(lambda s: lifecycle.stale_dispatched(s, 0.05))
    assert sorted(u.id for u in stale) == sorted(ids)
    claim = env.claim(unit_id=ids[0])  # a claimed unit is no longer stale
    assert claim is not None
    assert ids[0] not in {u.id for u in env.tx(lambda s: lifecycle.stale_dispatched(s, 0.05))}


def test_the_supervisor_finds_a_job_stuck_on_a_stage_without_units(env):
    """A job that reached a stage with no unit (before empty stages were passed over) has
    nothing that would ever reduce it: the supervisor lists it at once."""
    from tests.api.test_jobs import supervisor

    stuck, moving = env.job(), env.job()
    env.tx(lambda s: s.execute(update(Job).where(Job.id == stuck).values(stage="svm_refine")))
    with supervisor(env.app.state.settings) as sup:
        stalled = sup.stalled()
    assert stuck in stalled and moving not in stalled  # its units are pending
