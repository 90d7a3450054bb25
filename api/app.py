"""The FastAPI application factory (SPEC §5): routes, problem responses, health."""

from __future__ import annotations

from collections.abc import Callable

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from sqlalchemy import text
from starlette.exceptions import HTTPException

from api import apidocs, openapi
from api.db import make_engine, make_sessionmaker
from api.errors import PROBLEM_JSON, Problem
from api.limits import RateLimiter
from api.observability.metrics import Metrics
from api.observability.middleware import RequestMiddleware
from api.problems import problem_response
from api.settings import ServiceSettings
from api.storage import ArtifactStore
from api.strict_json import JsonGuard
from api.uploads.body_limit import BodyLimit


def check_metrics_token(token: str | None, header: str | None) -> None:
    """401 unless ``header`` is ``Bearer <token>`` (no check when no token is set)."""
    import hmac

    if token is None:
        return
    scheme, _, given = (header or "").partition(" ")
    if scheme.lower() != "bearer" or not hmac.compare_digest(given.strip().encode(),
                                                             token.encode()):
        raise Problem("/metrics wants Authorization: Bearer <TRANSIENT_METRICS_TOKEN>",
                      status=401, title="Unauthorized")


def _validation_detail(exc: RequestValidationError) -> Problem:
    errors = exc.errors()
    first = errors[0] if errors else {}
    where = ".".join(str(p) for p in first.get("loc", ()) if p != "body")
    return Problem(f"{where}: {first.get('msg', 'invalid')}" if where else
                   first.get("msg", "invalid request"), status=422,
                   title="Unprocessable content", field=where or None,
                   errors=[{"loc": list(e.get("loc", ())), "msg": e.get("msg")}
                           for e in errors[:20]])


def create_app(settings: ServiceSettings | None = None, job_events=None,
               queue_length: Callable[[], int | None] | None = None) -> FastAPI:
    """The service for ``settings`` (default: from ``TRANSIENT_*`` variables).

    ``job_events`` (an ``api.jobs.service.JobEvents``) hears of submitted and cancelled
    jobs; ``transient serve`` passes its executor's (``workers.runtime``), and its broker's
    ``queue_length`` for ``/metrics`` in the distributed mode (the app itself never
    imports the workers)."""
    from api.datasets.router import router as datasets
    from api.jobs.rethreshold import router as rethreshold
    from api.jobs.router import router as jobs
    from api.keys_router import router as keys
    from api.models.router import router as models
    from api.web import install as install_web
    from api.web import page_problem
    from api.webhooks.router import router as webhooks

    settings = settings or ServiceSettings()
    app = FastAPI(title="Transient", version="0.1.0", docs_url=None, redoc_url=None,
                  generate_unique_id_function=openapi.operation_id,
                  description="Training-as-a-service for detectors of contact-force "
                              "transients (Stolt et al.; Karlsson et al.).")
    engine = make_engine(settings.effective_database_url)
    app.state.settings = settings
    app.state.engine = engine
    app.state.sessions = make_sessionmaker(engine)
    app.state.store = ArtifactStore(settings.effective_artifacts_dir)
    app.state.job_events = job_events
    app.state.web_secret = None  # set by the web app (api.web.install)
    app.state.metrics = Metrics(app.state.sessions, queue_length)
    app.state.rate_limiter = RateLimiter(settings.rate_limit_per_s, settings.rate_limit_burst)
    app.add_middleware(JsonGuard)
    app.add_middleware(BodyLimit, max_bytes=settings.max_json_bytes)
    app.add_middleware(RequestMiddleware, metrics=app.state.metrics)

    @app.exception_handler(Problem)
    async def _problem(request: Request, exc: Problem) -> Response:
        return page_problem(request, exc) or problem_response(exc)

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        return problem_response(_validation_detail(exc))

    @app.exception_handler(HTTPException)
    async def _http(request: Request, exc: HTTPException) -> JSONResponse:
        return problem_response(Problem(str(exc.detail), status=exc.status_code,
                                        title=str(exc.detail)))

    @app.get("/healthz", tags=["health"])
    def healthz() -> dict:
        """The process is up."""
        return {"status": "ok"}

    @app.get("/readyz", tags=["health"], responses={503: {"content": {PROBLEM_JSON: {}}}})
    def readyz() -> JSONResponse:
        """The database answers and the artifact store is writable."""
        try:
            with engine.connect() as connection:
                connection.execute(text("SELECT 1"))
            path, handle = app.state.store.new_temp()
            handle.close()
            path.unlink()
        except Exception as exc:  # any failure means not ready
            return problem_response(Problem(f"not ready: {exc}", status=503,
                                            title="Service unavailable"))
        return JSONResponse({"status": "ready"})

    @app.get("/metrics", tags=["health"], response_class=Response,
             responses={200: {"content": {"text/plain": {}}}})
    def metrics(request: Request) -> Response:
        """Prometheus metrics: HTTP requests and latency; jobs, units and queue depth from
        the database (a snapshot at most 5 s old). With TRANSIENT_METRICS_TOKEN set it
        wants ``Authorization: Bearer <token>``; without, it is open like /healthz: do not
        expose it publicly then."""
        check_metrics_token(settings.metrics_token, request.headers.get("authorization"))
        body, content_type = app.state.metrics.render()
        return Response(body, media_type=content_type)

    app.include_router(datasets)
    app.include_router(jobs)
    app.include_router(models)
    app.include_router(rethreshold)
    app.include_router(webhooks)
    app.include_router(keys)
    openapi.install(app)
    apidocs.install(app)
    install_web(app)
    return app
