"""Problems as HTTP responses (RFC 9457): every :class:`~api.errors.Problem` a route or a
middleware raises becomes one ``application/problem+json`` answer, with the headers its
status calls for."""

from __future__ import annotations

from fastapi.responses import JSONResponse

from api.errors import PROBLEM_JSON, Problem


def problem_response(problem: Problem) -> JSONResponse:
    headers = {"WWW-Authenticate": "Bearer"} if problem.status == 401 else {}
    if "retry_after" in problem.extra:  # 429 of the limits (api/limits.py)
        headers["Retry-After"] = str(problem.extra["retry_after"])
    return JSONResponse(problem.body(), status_code=problem.status, media_type=PROBLEM_JSON,
                        headers=headers or None)
