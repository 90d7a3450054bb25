"""What every page of the web app shares: templates, the signed-in session, form CSRF."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any
from urllib.parse import quote

from fastapi import Depends, Request
from fastapi.responses import HTMLResponse, RedirectResponse
from fastapi.templating import Jinja2Templates

from api import deps
from api import signin as security
from api.errors import Problem

HERE = Path(__file__).parent
templates = Jinja2Templates(directory=HERE / "templates")


class SignInRequired(Exception):
    """A page was asked for without a valid session: answered by a redirect to sign-in."""

    def __init__(self, next_path: str) -> None:
        self.next_path = next_path


def signin_redirect(exc: SignInRequired) -> RedirectResponse:
    return RedirectResponse(f"/signin?next={quote(exc.next_path, safe='/')}", status_code=303)


def page_session(request: Request, db: deps.DbSession) -> security.WebSession:
    """The signed-in session of a page request (redirect to sign-in without one)."""
    web = security.request_session(request, db)
    if web is None:
        raise SignInRequired(request.url.path)
    return web


async def form_session(request: Request, db: deps.DbSession) -> security.WebSession:
    """The session of a form post, its CSRF token checked (403 if wrong)."""
    web = security.request_session(request, db)
    if web is None:
        raise SignInRequired("/")
    form = await request.form()
    request.state.form = form
    check = form.get(security.CSRF_FIELD) or request.headers.get(security.CSRF_HEADER)
    security.check_csrf(web, check if isinstance(check, str) else None)
    return web


Web = Annotated[security.WebSession, Depends(page_session)]
WebForm = Annotated[security.WebSession, Depends(form_session)]


def form_field(request: Request, name: str, default: str = "") -> str:
    value = request.state.form.get(name, default)
    return value.strip() if isinstance(value, str) else default


def render(request: Request, template: str, web: security.WebSession | None,
           status_code: int = 200, **context: Any) -> HTMLResponse:
    """A page: ``template`` with the session (workspace name, CSRF token) in its context."""
    return templates.TemplateResponse(request, template, {
        "web": web, "csrf": web.csrf if web else "", "path": request.url.path, **context},
        status_code=status_code)


def see_other(url: str) -> RedirectResponse:
    """After a successful form post: the page to show (POST/redirect/GET)."""
    return RedirectResponse(url, status_code=303)


def has_route(request: Request, method: str, path: str) -> bool:
    """Whether the service has the API route ``method path`` (pages link to what exists)."""
    return any(getattr(r, "path", None) == path and method in getattr(r, "methods", ())
               for r in request.app.routes)


def problem_page(request: Request, exc: Problem) -> HTMLResponse:
    """A problem met by a page or a form, shown as a page with the problem's words."""
    web = getattr(request.state, "web_session", None)
    return render(request, "problem.html", web, status_code=exc.status, problem=exc.body())
