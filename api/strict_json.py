"""JSON request bodies the service does not take although Python's parser would.

``json.loads`` reads ``NaN``, ``Infinity`` and integers of any size, and recurses as deep
as the body nests; stored, such values fail later (in a worker, a plot, a database
column). :class:`JsonGuard` checks every JSON body once, before any route reads it, and
answers 422 problem+json naming ``body``.
"""

from __future__ import annotations

import math

from starlette.exceptions import HTTPException

from api.errors import Problem, Unprocessable
from api.uploads.body_limit import STREAMED

#: nesting depth of a JSON body (objects and arrays); the deepest API body nests 3 levels
MAX_JSON_DEPTH = 32
INT64 = (1 << 63) - 1


class JsonRefused(ValueError):
    """A JSON body the service does not accept although Python's parser would."""


def _refuse_constant(name: str) -> float:
    raise JsonRefused(f"the non-finite number {name} is not allowed in JSON")


def _checked_int(text: str) -> int:
    if len(text.lstrip("-")) > 19 or abs(value := int(text)) > INT64:
        raise JsonRefused(f"the integer {text[:30]}{'…' if len(text) > 30 else ''} is beyond "
                          "64 bits")
    return value


def _checked_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise JsonRefused(f"the number {text[:30]} is too large (not a finite double)")
    return value


def _depth(value) -> int:
    deepest, todo = 0, [(value, 1)]
    while todo:
        item, level = todo.pop()
        if isinstance(item, dict | list):
            deepest = max(deepest, level)
            todo += [(v, level + 1) for v in (item.values() if isinstance(item, dict) else item)]
    return deepest


def strict_json(text: str | bytes):
    """Parse JSON refusing what Python's parser admits and the service must not store:
    ``NaN``/``Infinity`` (and numbers that overflow to them), integers beyond 64 bits,
    nesting deeper than :data:`MAX_JSON_DEPTH`. Raises :class:`JsonRefused` for those and
    ``ValueError`` for malformed JSON."""
    import json

    try:
        value = json.loads(text, parse_constant=_refuse_constant, parse_int=_checked_int,
                           parse_float=_checked_float)
    except RecursionError:
        raise JsonRefused(f"the JSON nests deeper than {MAX_JSON_DEPTH} levels") from None
    if _depth(value) > MAX_JSON_DEPTH:
        raise JsonRefused(f"the JSON nests deeper than {MAX_JSON_DEPTH} levels")
    return value


class JsonGuard:
    """ASGI middleware: a JSON request body is checked with :func:`strict_json` before
    any route sees it; a refused one answers 422 problem+json naming ``body``. Bodies are
    already capped (``api.uploads.body_limit``), and the streamed upload routes are left
    alone; malformed JSON is left to the route."""

    def __init__(self, app) -> None:
        self.app = app

    async def __call__(self, scope, receive, send) -> None:
        # streamed upload routes are not capped by BodyLimit, and answer 415 to JSON
        if scope["type"] != "http" or not _is_json(scope) or STREAMED.match(scope["path"]):
            await self.app(scope, receive, send)
            return
        from api.problems import problem_response

        messages, body = [], b""
        try:
            while True:
                message = await receive()
                messages.append(message)
                if message["type"] != "http.request":
                    break
                body += message.get("body", b"")
                if not message.get("more_body", False):
                    break
        except HTTPException as exc:
            # the body cap (api.uploads.body_limit) raises while the body is read; read here,
            # outside any route, nothing else would turn it into its problem response
            await problem_response(Problem(str(exc.detail), status=exc.status_code,
                                           title=str(exc.detail)))(scope, receive, send)
            return
        refusal = _refusal(body)
        if refusal is not None:
            await problem_response(Unprocessable(refusal, field="body"))(scope, receive, send)
            return

        async def replay():
            return messages.pop(0) if messages else await receive()

        await self.app(scope, replay, send)


def _is_json(scope) -> bool:
    """A JSON body, or one without a type (FastAPI reads those as JSON too)."""
    content_type = dict(scope["headers"]).get(b"content-type", b"").split(b";")[0].strip()
    return (content_type in (b"", b"application/json") or content_type.endswith(b"+json")) \
        and scope.get("method") in ("POST", "PUT", "PATCH", "DELETE")


def _refusal(body: bytes) -> str | None:
    if not body.strip():
        return None
    try:
        strict_json(body)
    except JsonRefused as exc:
        return str(exc)
    except ValueError:
        return None  # malformed: the route's parser answers 422 with the position
    return None
