"""Webhook use cases: the workspace's secret, the outbox row of an ended job, signing, and
the bookkeeping of deliveries. Functions flush but never commit (the request, the job's
final transition or the sender's short transactions do).

The body sent is ``{"job_id", "status", "model"}`` (``model``: ``{name, version}`` of the
registered version when the job succeeded, else null), compact JSON; the header
``X-Transient-Signature: sha256=<hex>`` is HMAC-SHA256 of exactly those bytes with the
workspace's secret at the time of sending (after a rotation, the new one).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import secrets
from datetime import datetime, timedelta

from sqlalchemy import select
from sqlalchemy.orm import Session

from api.db import Job, WebhookDelivery, Workspace
from api.db.models import utcnow
from api.errors import Unprocessable
from api.settings import ServiceSettings

from .targets import TargetRefused, check_url

SIGNATURE_HEADER = "X-Transient-Signature"
SECRET_PREFIX = "whsec_"


def signature(secret: str, body: bytes) -> str:
    """The ``X-Transient-Signature`` value of ``body``: ``sha256=`` + HMAC-SHA256 hex."""
    return "sha256=" + hmac.new(secret.encode(), body, hashlib.sha256).hexdigest()


def rotate_secret(session: Session, workspace: Workspace) -> str:
    """A new secret for the workspace (the old one stops signing at once); returned once."""
    workspace.webhook_secret = SECRET_PREFIX + secrets.token_urlsafe(32)
    workspace.webhook_secret_created_at = utcnow()
    session.flush()
    return workspace.webhook_secret


def checked_notify_url(url: str | None, workspace: Workspace,
                       settings: ServiceSettings) -> str | None:
    """A submission's ``notify_url`` if it may be used (422 naming ``notify_url``)."""
    if url is None:
        return None
    try:
        check_url(url, settings.webhook_hosts, settings.webhook_allow_private)
    except TargetRefused as exc:
        raise Unprocessable(f"notify_url: {exc}", field="notify_url") from None
    if workspace.webhook_secret is None:
        raise Unprocessable("notify_url: the workspace has no webhook secret to sign with; "
                            "create one first: POST /v1/webhooks/secret",
                            field="notify_url")
    return url


def payload(job: Job, model: dict | None) -> str:
    return json.dumps({"job_id": job.id, "status": job.status, "model": model},
                      separators=(",", ":"), sort_keys=True)


def job_ended(session: Session, job: Job, model: dict | None = None) -> None:
    """Add the ended job's webhook to the outbox, in the transaction of its transition."""
    if job.notify_url:
        session.add(WebhookDelivery(workspace_id=job.workspace_id, job_id=job.id,
                                    url=job.notify_url, payload=payload(job, model)))


def deliveries(session: Session, workspace_id: str, job_id: str | None,
               limit: int = 100) -> list[WebhookDelivery]:
    query = select(WebhookDelivery).where(WebhookDelivery.workspace_id == workspace_id)
    if job_id is not None:
        query = query.where(WebhookDelivery.job_id == job_id)
    return list(session.scalars(query.order_by(WebhookDelivery.created_at.desc(),
                                               WebhookDelivery.id).limit(limit)))


def backoff_s(attempts: int, settings: ServiceSettings) -> float:
    """The wait after the ``attempts``-th failed attempt: base × 2^(attempts−1), capped."""
    return min(settings.webhook_retry_base_s * 2 ** (attempts - 1),
               settings.webhook_retry_max_s)


def any_due(session: Session, now: datetime) -> bool:
    return session.scalar(select(WebhookDelivery.id).where(
        WebhookDelivery.status == "pending", WebhookDelivery.next_attempt_at <= now)
        .limit(1)) is not None


def claim_due(session: Session, now: datetime, lease_s: float,
              limit: int = 20) -> list[tuple[str, int, str, str, str | None]]:
    """Due deliveries, each claimed for ``lease_s`` (another sender skips it meanwhile;
    one that dies while sending leaves it due again: at least once). Returns (id,
    attempt, url, payload, secret) for each."""
    rows = session.scalars(
        select(WebhookDelivery).where(WebhookDelivery.status == "pending",
                                      WebhookDelivery.next_attempt_at <= now)
        .order_by(WebhookDelivery.next_attempt_at).limit(limit)
        .with_for_update(skip_locked=True)).all()
    claimed = []
    for row in rows:
        row.attempts += 1
        row.next_attempt_at = now + timedelta(seconds=lease_s)
        secret = session.scalar(select(Workspace.webhook_secret)
                                .where(Workspace.id == row.workspace_id))
        claimed.append((row.id, row.attempts, row.url, row.payload, secret))
    session.flush()
    return claimed


def record_attempt(session: Session, delivery_id: str, attempt: int, *, ok: bool,
                   status_code: int | None, error: str | None, final: bool,
                   settings: ServiceSettings) -> None:
    """The outcome of one attempt: delivered, failed for good (``final`` or attempts used
    up), or due again after the backoff. A claim that lapsed (another sender took the
    row since) records nothing."""
    row = session.scalars(select(WebhookDelivery).where(WebhookDelivery.id == delivery_id)
                          .with_for_update()).one_or_none()
    if row is None or row.status != "pending" or row.attempts != attempt:
        return
    now = utcnow()
    row.last_attempt_at, row.last_status_code = now, status_code
    row.last_error = error[:2000] if error else None
    if ok:
        row.status, row.delivered_at = "delivered", now
    elif final or row.attempts >= settings.webhook_max_attempts:
        row.status = "failed"
    else:
        row.next_attempt_at = now + timedelta(seconds=backoff_s(row.attempts, settings))
    session.flush()
