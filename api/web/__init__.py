"""The operators' web app (SPEC §8): server-rendered pages (Jinja2 + htmx) and a uPlot
recording viewer, served by ``transient serve`` beside the API, on the same services.
The vendored front-end libraries live in ``static/vendor/`` with their licences."""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.staticfiles import StaticFiles

from api.errors import Problem
from api.signin import SecurityHeaders, load_secret

from .common import HERE, SignInRequired, problem_page, signin_redirect

API_PATHS = ("/v1/", "/healthz", "/readyz", "/metrics", "/openapi.json", "/docs", "/redoc")


def is_page(request: Request) -> bool:
    """Whether a request is the web app's (answered in HTML), not the API's (JSON)."""
    wants_json = "application/json" in request.headers.get("accept", "")
    return not wants_json and not request.url.path.startswith(API_PATHS)


def install(app: FastAPI) -> None:
    """Add the web app to the service: its secret, pages, static files and headers."""
    from . import auth, datasets_pages, jobs_pages, keys_pages, models_pages

    settings = app.state.settings
    app.state.web_secret = load_secret(settings.session_secret, settings.data_path)
    app.add_middleware(SecurityHeaders)
    app.mount("/static", StaticFiles(directory=HERE / "static"), name="static")
    for module in (auth, datasets_pages, jobs_pages, models_pages, keys_pages):
        app.include_router(module.router)

    @app.exception_handler(SignInRequired)
    async def _signin(request: Request, exc: SignInRequired):
        return signin_redirect(exc)


def page_problem(request: Request, exc: Problem):
    """The problem as a page for the web app's requests, else ``None`` (the API's JSON)."""
    return problem_page(request, exc) if is_page(request) else None
