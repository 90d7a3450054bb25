"""Request-scoped dependencies: the database session (committed at the request boundary)
and the caller's workspace from ``Authorization: Bearer <key>``."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Request, Security
from fastapi.security import HTTPAuthorizationCredentials
from sqlalchemy.orm import Session

from api.db import Workspace
from api.errors import Unauthorized
from api.limits import check_rate
from api.openapi import BEARER
from api.storage import ArtifactStore


def session(request: Request) -> Iterator[Session]:
    """One session per request: commit when the handler returns, roll back if it raises."""
    with request.app.state.sessions() as s:
        try:
            yield s
            s.commit()
        except BaseException:
            s.rollback()
            raise


def store(request: Request) -> ArtifactStore:
    return request.app.state.store


# scope "function": the commit runs when the handler returns, *before* the response is
# sent — a client told 201 must find its object even if the process dies right after
DbSession = Annotated[Session, Depends(session, scope="function")]


def workspace(request: Request, db: DbSession,
              bearer: Annotated[HTTPAuthorizationCredentials | None, Security(BEARER)],
              ) -> Workspace:
    """The caller's workspace; a missing, malformed, unknown or revoked key is one 401.
    Through ``BEARER`` every operation that depends on this one lists the bearer scheme
    in the OpenAPI document.

    Without an ``Authorization`` header the web app's session cookie counts too (its
    state-changing requests must carry the CSRF token: ``api.signin``)."""
    from api.keys import parse_key, verify

    header = request.headers.get("authorization")
    if header is None and request.app.state.web_secret is not None:
        from api import signin

        web = signin.request_session(request, db)
        if web is not None:
            if request.method in signin.UNSAFE_METHODS:
                signin.check_csrf(web, request.headers.get(signin.CSRF_HEADER))
            check_rate(request.app.state.rate_limiter, web.workspace.id)
            return web.workspace
    found = verify(db, bearer.credentials.strip()) if bearer is not None else None
    if found is None:
        raise Unauthorized("a valid API key is required: Authorization: Bearer <key>")
    # the bucket is the key's public prefix: no secret is kept in memory
    check_rate(request.app.state.rate_limiter, parse_key(bearer.credentials.strip()) or "")
    return found


CurrentWorkspace = Annotated[Workspace, Depends(workspace)]
Store = Annotated[ArtifactStore, Depends(store)]
