"""Sign-in with an API key and sign-out (SPEC §8)."""

from __future__ import annotations

from urllib.parse import urlsplit

from fastapi import APIRouter, Form, Request
from fastapi.responses import RedirectResponse

from api import deps
from api import signin as security

from .common import WebForm, render, see_other

router = APIRouter(include_in_schema=False)


def safe_next(value: str | None) -> str:
    """Where to go after signing in: a path on this site only (no open redirect)."""
    if not value:
        return "/datasets"
    parts = urlsplit(value)
    if parts.scheme or parts.netloc or not value.startswith("/") or value.startswith("//"):
        return "/datasets"
    return value


@router.get("/")
def home(request: Request, db: deps.DbSession):
    signed_in = security.request_session(request, db) is not None
    return see_other("/datasets" if signed_in else "/signin")


@router.get("/signin")
def signin_page(request: Request, next: str | None = None):
    return render(request, "signin.html", None, next=safe_next(next))


@router.post("/signin")
def signin(request: Request, db: deps.DbSession, key: str = Form(max_length=300),
           next: str | None = Form(None, max_length=2000)):
    """Exchange an API key for a session cookie; a wrong key shows the form again (401).
    A sign-in posted from another site is refused (its Origin differs: login CSRF)."""
    security.check_origin(request)
    row = security.key_row(db, key.strip())
    if row is None:
        return render(request, "signin.html", None, status_code=401, next=safe_next(next),
                      error="That key is not valid (unknown, malformed or revoked).")
    settings = request.app.state.settings
    lifetime = settings.session_hours * 3600
    token = security.issue_token(request.app.state.web_secret, row, lifetime)
    response = RedirectResponse(safe_next(next), status_code=303)
    response.set_cookie(security.SESSION_COOKIE, token, max_age=int(lifetime), path="/",
                        httponly=True, samesite="strict",
                        secure=request.url.scheme == "https")
    return response


@router.post("/signout")
def signout(web: WebForm):
    response = see_other("/signin")
    response.delete_cookie(security.SESSION_COOKIE, path="/", httponly=True,
                           samesite="strict")
    return response
