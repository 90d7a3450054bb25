"""What ``transient serve`` runs beside the HTTP app: the supervisor thread, the webhook
sender thread and, in the embedded mode, the local pool; in the distributed mode, the
broker publisher instead."""

from __future__ import annotations

import threading

from api.jobs.service import JobEvents
from api.settings import ServiceSettings


class ServiceRuntime(JobEvents):
    def __init__(self, settings: ServiceSettings) -> None:
        from .pool import LocalPool
        from .supervisor import Supervisor
        from .webhooks import WebhookSender

        self.settings = settings
        self.publisher = None
        self.pool = None
        if settings.is_embedded:
            self.pool = LocalPool(settings)
        else:
            from .celery_app import make_celery
            from .dispatch import CeleryPublisher

            self.publisher = CeleryPublisher(make_celery(settings))
        self.supervisor = Supervisor(settings, self.publisher)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self.supervisor.run, args=(self._stop,),
                                        daemon=True, name="supervisor")
        self.webhooks = WebhookSender(settings)
        self._webhooks = threading.Thread(target=self.webhooks.run, args=(self._stop,),
                                          daemon=True, name="webhooks")

    def start(self) -> ServiceRuntime:
        if self.pool is not None:
            self.pool.start()
        self._thread.start()
        self._webhooks.start()
        return self

    def request_stop(self) -> None:
        """Begin stopping without waiting (from a signal handler): the local pool takes no
        new unit and replaces no process from now on."""
        if self.pool is not None:
            self.pool.request_stop()

    def stop(self) -> None:
        """Stop the supervisor, then the local pool (each process finishes its unit)."""
        self._stop.set()
        self.supervisor.wake.set()
        self.webhooks.wake.set()
        self._thread.join(30)
        self._webhooks.join(30)
        if self.pool is not None:
            self.pool.stop()

    def queue_length(self) -> int | None:
        """Messages waiting in the broker's queue (distributed mode), for ``/metrics``."""
        return self.publisher.queue_length() if self.publisher is not None else None

    # -- JobEvents --------------------------------------------------------------------
    def submitted(self) -> None:
        self.supervisor.wake.set()

    def cancelled(self, unit_ids: list[str]) -> None:
        if self.publisher is not None:
            self.publisher.revoke(unit_ids)
