"""The keys page: the workspace's API keys (prefixes only), create one, revoke one."""

from __future__ import annotations

from fastapi import APIRouter, Request
from sqlalchemy import select

from api import deps
from api.db import ApiKey
from api.errors import NotFound
from api.keys import create_key

from .common import Web, WebForm, render, see_other

router = APIRouter(include_in_schema=False)


def workspace_keys(db, workspace_id: str) -> list[ApiKey]:
    return list(db.scalars(select(ApiKey).where(ApiKey.workspace_id == workspace_id)
                           .order_by(ApiKey.created_at, ApiKey.prefix)))


@router.get("/keys")
def keys_page(request: Request, web: Web, db: deps.DbSession):
    return render(request, "keys.html", web, keys=workspace_keys(db, web.workspace.id))


@router.post("/keys")
def create(request: Request, web: WebForm, db: deps.DbSession):
    """A new key, shown once on the page that answers (never stored in plaintext)."""
    plaintext = create_key(db, web.workspace)
    return render(request, "keys.html", web, status_code=201, created=plaintext,
                  keys=workspace_keys(db, web.workspace.id))


@router.post("/keys/{prefix}/revoke")
def revoke(prefix: str, web: WebForm, db: deps.DbSession):
    """Revoke one of the workspace's keys (revoking the signed-in one signs out)."""
    from api.db.models import utcnow

    row = db.scalar(select(ApiKey).where(ApiKey.workspace_id == web.workspace.id,
                                         ApiKey.prefix == prefix))
    if row is None:
        raise NotFound("no such key in this workspace")
    if row.revoked_at is None:
        row.revoked_at = utcnow()
    return see_other("/keys" if prefix != web.prefix else "/signin")
