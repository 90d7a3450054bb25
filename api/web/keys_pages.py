"""The keys page: the workspace's API keys (prefixes only), create one, revoke one."""

from __future__ import annotations

from fastapi import APIRouter, Request

from api import deps, keys
from api.db import ApiKey
from api.errors import NotFound
from api.keys import create_key

from .common import Web, WebForm, render, see_other

router = APIRouter(include_in_schema=False)


def workspace_keys(db, workspace_id: str) -> list[ApiKey]:
    return keys.workspace_keys(db, workspace_id)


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
    if not keys.revoke_workspace_key(db, web.workspace.id, prefix):
        raise NotFound("no such key in this workspace")
    return see_other("/keys" if prefix != web.prefix else "/signin")
