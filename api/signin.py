"""Sessions, CSRF tokens and security headers of the web app (SPEC §8).

Signing in with an API key sets the cookie ``transient_session`` (HttpOnly, SameSite=Strict,
Path=/, Secure when served over https) to a signed token, never the key::

    v1.<key prefix>.<expiry, unix s>.<HMAC-SHA256(secret, "v1.<prefix>.<expiry>.<key hash>")>

The server checks the signature and the expiry, and that the key is still there and not
revoked, on every request: revoking a key ends its sessions at once. The signature covers
the key's stored hash, so a token cannot outlive a key re-issued under the same prefix,
and the server-side ``secret`` (``TRANSIENT_SESSION_SECRET``, or a random one kept in
``<data-dir>/session-secret``) means a database leak alone forges no session.

CSRF: every form carries, and every script or htmx request sends in ``X-CSRF-Token``, the
token ``HMAC-SHA256(secret, "csrf." + session token)``; a state-changing request
authenticated by the cookie without it is refused (403). SameSite=Strict stops the cookie
from riding on cross-site requests in the first place; the token is the second lock.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import time
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session, joinedload

from api.db import ApiKey, Workspace
from api.errors import Problem
from api.keys import parse_key

SESSION_COOKIE = "transient_session"
CSRF_HEADER = "x-csrf-token"
CSRF_FIELD = "csrf_token"
SECRET_FILE = "session-secret"
UNSAFE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})

#: the policy of every page: scripts, styles and everything else from this origin only
CSP = ("default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
       "connect-src 'self'; font-src 'self'; frame-src 'self'; frame-ancestors 'self'; "
       "form-action 'self'; base-uri 'none'; object-src 'none'")


class Forbidden(Problem):
    status, title = 403, "Forbidden"


def load_secret(configured: str | None, data_dir: Path) -> bytes:
    """The signing secret: the configured one, else ``<data_dir>/session-secret`` (created
    with 256 random bits, readable only by this user, on first use)."""
    if configured:
        return configured.encode()
    path = data_dir / SECRET_FILE
    try:
        return path.read_bytes().strip()
    except FileNotFoundError:
        pass
    data_dir.mkdir(parents=True, exist_ok=True)
    value = secrets.token_hex(32).encode()
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:  # another process made it first: use theirs
        return path.read_bytes().strip()
    with os.fdopen(fd, "wb") as handle:
        handle.write(value)
    return value


def _sign(secret: bytes, message: str) -> str:
    return hmac.new(secret, message.encode(), hashlib.sha256).hexdigest()


def issue_token(secret: bytes, key: ApiKey, lifetime_s: float, now: float | None = None) -> str:
    """A session token for ``key`` valid for ``lifetime_s`` seconds."""
    expires = int((time.time() if now is None else now) + lifetime_s)
    body = f"v1.{key.prefix}.{expires}"
    return f"{body}.{_sign(secret, f'{body}.{key.secret_hash}')}"


@dataclass(frozen=True)
class WebSession:
    """A verified session: the key's workspace (and its name, readable after the request's
    transaction has ended), the key's prefix, the token and its CSRF token."""

    workspace: Workspace
    workspace_name: str
    prefix: str
    token: str
    csrf: str


def csrf_token(secret: bytes, token: str) -> str:
    return _sign(secret, f"csrf.{token}")


def verify_token(session: Session, secret: bytes, token: str | None,
                 now: float | None = None) -> WebSession | None:
    """The session of a valid, unexpired token whose key is still valid; else ``None``."""
    if not token or len(token) > 200:
        return None
    parts = token.split(".")
    if len(parts) != 4 or parts[0] != "v1" or not parts[2].isdigit():
        return None
    _, prefix, expires, signature = parts
    if int(expires) < (time.time() if now is None else now):
        return None
    row = session.scalars(select(ApiKey).options(joinedload(ApiKey.workspace))
                          .where(ApiKey.prefix == prefix)).one_or_none()
    if row is None or row.revoked_at is not None:
        return None
    expected = _sign(secret, f"v1.{prefix}.{expires}.{row.secret_hash}")
    if not hmac.compare_digest(expected.encode(), signature.encode()):
        return None
    return WebSession(row.workspace, row.workspace.name, prefix, token,
                      csrf_token(secret, token))


def key_row(session: Session, plaintext: str) -> ApiKey | None:
    """The unrevoked key row of a presented plaintext key (what sign-in checks)."""
    from api.keys import verify

    prefix = parse_key(plaintext)
    if prefix is None or verify(session, plaintext) is None:
        return None
    return session.scalars(select(ApiKey).where(ApiKey.prefix == prefix)).one()


def check_csrf(web: WebSession, presented: str | None) -> None:
    """403 unless ``presented`` is the session's CSRF token."""
    if not presented or not hmac.compare_digest(web.csrf.encode(), presented.encode()):
        raise Forbidden("missing or wrong CSRF token: reload the page and try again",
                        field=CSRF_FIELD)


def check_origin(request) -> None:
    """403 when a browser says the request comes from another origin than this site."""
    origin = request.headers.get("origin")
    own = f"{request.url.scheme}://{request.url.netloc}"
    if origin is not None and origin != own:
        raise Forbidden(f"a request from {origin[:200]} may not sign in here")


def request_session(request, db: Session) -> WebSession | None:
    """The web session of a request's cookie, if valid (cached on the request)."""
    if not hasattr(request.state, "web_session"):
        request.state.web_session = verify_token(db, request.app.state.web_secret,
                                                 request.cookies.get(SESSION_COOKIE))
    return request.state.web_session


class SecurityHeaders:
    """ASGI middleware: the CSP and the usual hardening headers on every response but the
    API explorers (``/docs``, ``/redoc``), which bring their own pages."""

    EXEMPT = ("/docs", "/redoc")

    def __init__(self, app) -> None:
        self.app = app

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http" or scope["path"].startswith(self.EXEMPT):
            await self.app(scope, receive, send)
            return

        async def with_headers(message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                present = {name.lower() for name, _ in headers}
                extra = {b"content-security-policy": CSP.encode(),
                         b"x-content-type-options": b"nosniff",
                         b"referrer-policy": b"same-origin",
                         b"x-frame-options": b"SAMEORIGIN"}
                headers += [(k, v) for k, v in extra.items() if k not in present]
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, with_headers)
