"""HTTP routes of the caller's API keys: list (prefixes only), create (the key shown once),
revoke. Another workspace's keys answer 404 like keys that do not exist."""

from __future__ import annotations

from fastapi import APIRouter, Response

from api import deps
from api.datasets.router import PROBLEM
from api.errors import NotFound

from . import keys
from .keys_schemas import KeyOut

router = APIRouter(prefix="/v1/keys", tags=["keys"])
ERRORS = {401: PROBLEM, 404: PROBLEM, 422: PROBLEM, 429: PROBLEM}


def _view(row, plaintext: str | None = None) -> KeyOut:
    return KeyOut(prefix=row.prefix, created_at=row.created_at, revoked_at=row.revoked_at,
                  key=plaintext)


@router.get("", response_model=list[KeyOut], responses=ERRORS)
def list_keys(ws: deps.CurrentWorkspace, db: deps.DbSession):
    """The workspace's keys, oldest first: prefixes and dates, never a secret."""
    return [_view(row) for row in keys.workspace_keys(db, ws.id)]


@router.post("", status_code=201, response_model=KeyOut, responses=ERRORS)
def create_key(ws: deps.CurrentWorkspace, db: deps.DbSession):
    """A new key of the workspace. The answer is the only time it is shown: only its
    SHA-256 is stored."""
    plaintext = keys.create_key(db, ws)
    return _view(keys.workspace_key(db, ws.id, keys.parse_key(plaintext)), plaintext)


@router.delete("/{prefix}", status_code=204, responses=ERRORS)
def revoke_key(prefix: str, ws: deps.CurrentWorkspace, db: deps.DbSession):
    """Revoke one of the workspace's keys (``prefix`` or ``tr_<prefix>``): from now on it
    answers 401. Revoking a revoked key changes nothing."""
    if not keys.revoke_workspace_key(db, ws.id, prefix):
        raise NotFound(f"the workspace has no key {prefix!r}")
    return Response(status_code=204)
