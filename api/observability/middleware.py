"""The ASGI middleware of every request: its id, its access log line and its metrics.

A plain ASGI middleware (not ``BaseHTTPMiddleware``): it does not buffer streamed bodies
(bundle downloads) and the context variable it sets is the one the handler sees. The id is
the client's ``X-Request-ID`` when that is a sane token (1–64 of ``[A-Za-z0-9._-]``),
else a new one; it is echoed in the response's ``X-Request-ID``. The route label is the
template of the route the router matched (set in the scope as it routes), so it is known
only after the app has run.
"""

from __future__ import annotations

import logging
import time

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .logs import bound, new_request_id, sane_request_id
from .metrics import UNMATCHED, Metrics

log = logging.getLogger("transient.access")
HEADER = b"x-request-id"
#: the status counted for a request whose client left before it was answered (nginx's)
CLIENT_CLOSED = 499


def route_template(scope: Scope) -> str:
    """The matched route's path template, or ``unmatched``."""
    route = scope.get("route")
    path = getattr(route, "path", None)
    return path if isinstance(path, str) and path else UNMATCHED


class RequestMiddleware:
    def __init__(self, app: ASGIApp, metrics: Metrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        given = dict(scope.get("headers") or []).get(HEADER, b"").decode("latin-1")
        rid = sane_request_id(given) or new_request_id()
        status = 500  # what is counted if the app raises before it answers
        started = False

        async def send_with_id(message: Message) -> None:
            nonlocal status, started
            if message["type"] == "http.response.start":
                status, started = message["status"], True
                headers = [(k, v) for k, v in message.get("headers", []) if k.lower() != HEADER]
                message = {**message, "headers": [*headers, (HEADER, rid.encode())]}
            await send(message)

        start = time.perf_counter()
        with bound(request_id=rid):
            failed: BaseException | None = None
            try:
                await self.app(scope, receive, send_with_id)
            except BaseException as exc:
                failed = exc
                if not isinstance(exc, Exception) and not started:
                    status = CLIENT_CLOSED  # cancelled: the client left before the answer
                raise
            finally:
                seconds = time.perf_counter() - start
                route, method = route_template(scope), scope.get("method", "")
                self.metrics.observe(method, route, status, seconds)
                # an exception is an error; a cancellation (the client left) is not
                log.log(logging.ERROR if isinstance(failed, Exception) else logging.INFO,
                        "%s %s %d %.1f ms", method, route, status, seconds * 1000,
                        exc_info=failed if isinstance(failed, Exception) else None,
                        extra={"method": method, "route": route, "path": scope.get("path"),
                               "status": status, "duration_ms": round(seconds * 1000, 3)})
