"""HTTP routes of webhooks: the workspace's signing secret and the delivery log."""

from __future__ import annotations

from fastapi import APIRouter

from api import deps
from api.datasets.router import PROBLEM

from . import service
from .schemas import DeliveryOut, SecretOut

router = APIRouter(prefix="/v1/webhooks", tags=["webhooks"])
ERRORS = {401: PROBLEM, 404: PROBLEM, 422: PROBLEM}


@router.post("/secret", status_code=201, response_model=SecretOut, responses=ERRORS)
def rotate_webhook_secret(ws: deps.CurrentWorkspace, db: deps.DbSession):
    """Create the workspace's webhook secret, or replace it (the old one stops signing at
    once). The answer is the only time the secret is shown: keep it where the receiver
    checks ``X-Transient-Signature`` (HMAC-SHA256 of the body)."""
    secret = service.rotate_secret(db, ws)
    return SecretOut(configured=True, created_at=ws.webhook_secret_created_at, secret=secret)


@router.get("/secret", response_model=SecretOut, responses=ERRORS)
def get_webhook_secret(ws: deps.CurrentWorkspace):
    """Whether the workspace has a webhook secret, and since when (never the secret)."""
    return SecretOut(configured=ws.webhook_secret is not None,
                     created_at=ws.webhook_secret_created_at)


@router.get("/deliveries", response_model=list[DeliveryOut], responses=ERRORS)
def list_webhook_deliveries(ws: deps.CurrentWorkspace, db: deps.DbSession,
                            job_id: str | None = None):
    """The workspace's webhooks, newest first (at most 100): status, attempts and the
    last answer of each."""
    return service.deliveries(db, ws.id, job_id)
