"""One error base class for the service, rendered as RFC 9457 problem details.

Services and parsers raise :class:`Problem` (or a subclass); the app maps it to an
``application/problem+json`` response with the same status, title and detail. Extra
members (e.g. ``file``, ``row``, ``column``, ``field``) name where the problem is.
"""

from __future__ import annotations

from typing import Any

PROBLEM_JSON = "application/problem+json"


class Problem(Exception):
    """A client-visible error: HTTP ``status``, a short ``title``, a ``detail`` sentence."""

    status: int = 400
    title: str = "Bad request"

    def __init__(
        self, detail: str, *, status: int | None = None, title: str | None = None,
        **extra: Any,
    ) -> None:
        super().__init__(detail)
        self.detail = detail
        if status is not None:
            self.status = status
        if title is not None:
            self.title = title
        self.extra = {k: v for k, v in extra.items() if v is not None}

    def body(self) -> dict[str, Any]:
        return {"type": "about:blank", "title": self.title, "status": self.status,
                "detail": self.detail, **self.extra}


class NotFound(Problem):
    status, title = 404, "Not found"


class Unauthorized(Problem):
    status, title = 401, "Unauthorized"


class PayloadTooLarge(Problem):
    status, title = 413, "Payload too large"


class UnsupportedMediaType(Problem):
    status, title = 415, "Unsupported media type"


class Conflict(Problem):
    status, title = 409, "Conflict"


class Unprocessable(Problem):
    status, title = 422, "Unprocessable content"
