"""The Celery app of the distributed mode (SPEC §6): Redis broker, one queue, JSON only.

Delivery settings that make a lost worker lose nothing: ``acks_late`` (a message is acked
after its unit ran) with ``task_reject_on_worker_lost`` (a killed child's message goes
back to the queue), one message prefetched per process, and a hard time limit per unit
that stays below the Redis visibility timeout (checked by the settings, so a worker
refuses to start otherwise: a message of a still-running unit must not be redelivered).
Messages are only hints: the unit row in the database is the truth (``api.jobs.lifecycle``).
No chords, no result backend. Logging is ours (:func:`use_transient_logging`), not Celery's.
"""

from __future__ import annotations

from celery import Celery, signals

from api.settings import ServiceSettings

QUEUE = "transient"
RUN_UNIT = "transient.run_unit"


def make_celery(settings: ServiceSettings) -> Celery:
    """The app for ``settings`` (``settings.broker_url`` must be set)."""
    if settings.broker_url is None:
        raise ValueError("TRANSIENT_BROKER_URL is not set (the distributed mode needs Redis)")
    app = Celery("transient", broker=settings.broker_url, include=["workers.tasks"])
    app.conf.update(
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        task_time_limit=settings.unit_time_limit_s,
        broker_transport_options={"visibility_timeout": settings.visibility_timeout_s},
        task_default_queue=QUEUE,
        task_ignore_result=True,
        task_serializer="json",
        accept_content=["json"],
        broker_connection_retry_on_startup=True,
        broker_connection_max_retries=None,
        broker_connection_timeout=2.0,
        worker_send_task_events=False,
        worker_cancel_long_running_tasks_on_connection_loss=False,
    )
    app.transient_settings = settings
    return app


def use_transient_logging(log_format: str, level: str) -> None:
    """Let Celery log through ``api.observability.logs`` instead of its own handlers: with
    a receiver on its ``setup_logging`` signal, Celery configures no logging at all, in the
    worker and in its pool children, so its lines ("ready.", task received/succeeded, lost
    workers) come out in the same format as ours, with the job and unit ids of a unit.
    (One line escapes: "worker: Warm shutdown (MainProcess)", which Celery's signal
    handler prints to stdout itself.)"""
    import logging

    from billiard.util import LOGGER_NAME

    from api.observability.logs import setup_logging

    def configure(**_: object) -> None:
        handler = setup_logging(log_format, level)
        # billiard's own logger ("Process … exited with …") does not propagate: give it
        # the same handler, at Celery's usual level for it
        pool_logger = logging.getLogger(LOGGER_NAME)
        pool_logger.handlers = [handler]
        pool_logger.setLevel(logging.WARNING)

    signals.setup_logging.connect(configure, weak=False)
