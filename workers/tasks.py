"""The one Celery task: a thin shell around :class:`workers.runner.UnitRunner`."""

from __future__ import annotations

from celery import shared_task

from .runner import UnitRunner

_runner: dict[int, UnitRunner] = {}


def runner_for(app) -> UnitRunner:
    """This process's runner (made after the fork: engines are not shared across forks)."""
    import os

    from .dispatch import CeleryPublisher, dispatch

    pid = os.getpid()
    if pid not in _runner:
        publisher = CeleryPublisher(app)
        runner = UnitRunner(app.transient_settings)
        # the fast path of the outbox: publish a new stage's units right after its commit
        runner.after_advance = lambda job_id, applied: dispatch(runner.sessions, publisher,
                                                                quiet=True)
        _runner.clear()
        _runner[pid] = runner
    return _runner[pid]


@shared_task(name="transient.run_unit", bind=True, ignore_result=True)
def run_unit(self, unit_id: str) -> bool:
    """Run the unit ``unit_id`` if it is still claimable (a duplicate message is a no-op)."""
    return runner_for(self.app).execute(unit_id)
