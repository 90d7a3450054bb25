"""The webhook sender of ``transient serve``: delivers the outbox (``webhook_deliveries``).

A thread beside the supervisor, never a request: each pass claims the due deliveries in
one short transaction (a claim is a lease of ``timeout + LEASE_MARGIN_S``: a sender that
dies while sending leaves the row due again, so every webhook arrives at least once),
POSTs each outside any transaction — signed, redirects not followed, the target's
addresses checked again (``api.webhooks.targets``) — and records the answer in another.
A 2xx delivers; anything else is retried after ``TRANSIENT_WEBHOOK_RETRY_BASE_S`` ×
2^(attempt−1) (capped at ``TRANSIENT_WEBHOOK_RETRY_MAX_S``) up to
``TRANSIENT_WEBHOOK_MAX_ATTEMPTS``; a target refused by the checks fails at once.
Receivers should deduplicate by ``X-Transient-Delivery``.
"""

from __future__ import annotations

import logging
import threading

import httpx

from api.db import in_transaction, make_engine, make_sessionmaker, read_only
from api.db.models import utcnow
from api.settings import ServiceSettings
from api.webhooks.service import (
    SIGNATURE_HEADER,
    any_due,
    claim_due,
    record_attempt,
    signature,
)
from api.webhooks.targets import TargetRefused, check_resolved

log = logging.getLogger("transient.webhooks")

#: a claim outlasts one attempt's timeout by this much
LEASE_MARGIN_S = 30.0
USER_AGENT = "transient-webhooks/0.1"


class WebhookSender:
    def __init__(self, settings: ServiceSettings) -> None:
        self.settings = settings
        self.engine = make_engine(settings.effective_database_url)
        self.sessions = make_sessionmaker(self.engine)
        self.http = httpx.Client(timeout=settings.webhook_timeout_s, follow_redirects=False,
                                 headers={"User-Agent": USER_AGENT})
        self.wake = threading.Event()

    def deliver_due(self) -> int:
        """One pass: send every due delivery once; returns how many were attempted."""
        s = self.settings
        lease = s.webhook_timeout_s + LEASE_MARGIN_S
        with read_only(self.sessions) as session:  # no write lock while nothing is due
            if not any_due(session, utcnow()):
                return 0
        claimed = in_transaction(self.sessions, lambda x: claim_due(x, utcnow(), lease))
        for delivery_id, attempt, url, payload, secret in claimed:
            outcome = self._send(delivery_id, attempt, url, payload.encode(), secret)
            in_transaction(self.sessions, lambda x, o=outcome, d=delivery_id, a=attempt:
                           record_attempt(x, d, a, settings=s, **o))
        return len(claimed)

    def _send(self, delivery_id: str, attempt: int, url: str, body: bytes,
              secret: str | None) -> dict:
        s = self.settings
        try:
            check_resolved(url, s.webhook_hosts, s.webhook_allow_private)
        except TargetRefused as exc:
            log.warning("webhook %s refused: %s", delivery_id, exc)
            return {"ok": False, "status_code": None, "error": str(exc), "final": True}
        if secret is None:
            return {"ok": False, "status_code": None, "final": True,
                    "error": "the workspace has no webhook secret to sign with"}
        headers = {"Content-Type": "application/json", SIGNATURE_HEADER: signature(secret, body),
                   "X-Transient-Delivery": delivery_id, "X-Transient-Attempt": str(attempt)}
        try:
            answer = self.http.post(url, content=body, headers=headers)
        except httpx.HTTPError as exc:
            log.info("webhook %s attempt %d: %s", delivery_id, attempt, exc)
            return {"ok": False, "status_code": None, "final": False,
                    "error": f"{type(exc).__name__}: {exc}"}
        ok = 200 <= answer.status_code < 300
        log.info("webhook %s attempt %d: %d", delivery_id, attempt, answer.status_code)
        return {"ok": ok, "status_code": answer.status_code, "final": False,
                "error": None if ok else f"answered {answer.status_code}"}

    def run(self, stop: threading.Event) -> None:
        """Deliver every ``relay_interval_s`` (or when woken) until ``stop`` is set."""
        while not stop.is_set():
            try:
                self.deliver_due()
            except Exception:  # the database is away: try again next pass
                log.exception("webhook delivery pass failed")
            self.wake.wait(self.settings.relay_interval_s)
            self.wake.clear()
        self.http.close()
        self.engine.dispose()
