"""Structured logs: one JSON object per line, carrying the request, job and unit ids.

The ids live in context variables: the HTTP middleware binds ``request_id`` for the
duration of a request (FastAPI copies the context into the thread that runs a sync
handler), and the unit runner binds ``job_id`` and ``unit_id`` around a unit, so any log
line written meanwhile — by our code, SQLAlchemy, Celery or uvicorn — carries them.
``setup_logging`` installs the one handler of the root logger for ``transient serve``, its
local pool processes and ``transient worker`` (and Celery's pool children, through
Celery's ``setup_logging`` signal); ``text`` is the same information for a terminal.
"""

from __future__ import annotations

import json
import logging
import re
import sys
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from datetime import UTC, datetime
from typing import Any, TextIO

#: the request being served, the job and the unit being run (None where unknown)
request_id: ContextVar[str | None] = ContextVar("transient_request_id", default=None)
job_id: ContextVar[str | None] = ContextVar("transient_job_id", default=None)
unit_id: ContextVar[str | None] = ContextVar("transient_unit_id", default=None)
_CONTEXT = {"request_id": request_id, "job_id": job_id, "unit_id": unit_id}

LOG_FORMATS = ("json", "text")
#: chatty third-party loggers held at WARNING (alembic lists its plugins at every start)
QUIET = ("alembic.runtime.plugins",)
#: a client's X-Request-ID is used only if it is a short, plain token
_SANE_ID = re.compile(r"[A-Za-z0-9._-]{1,64}")
#: attributes every LogRecord has; anything else on a record came from ``extra=``
_STANDARD = set(logging.LogRecord("", 0, "", 0, "", (), None).__dict__) | {
    "message", "asctime", "color_message", "taskName"}


def sane_request_id(value: str | None) -> str | None:
    """``value`` if it is 1–64 characters of ``[A-Za-z0-9._-]``, else None."""
    return value if value is not None and _SANE_ID.fullmatch(value) else None


def new_request_id() -> str:
    return uuid.uuid4().hex


@contextmanager
def bound(**ids: str | None) -> Iterator[None]:
    """Bind ``request_id``, ``job_id`` and/or ``unit_id`` for the duration of the block."""
    tokens = [(_CONTEXT[name], _CONTEXT[name].set(value)) for name, value in ids.items()]
    try:
        yield
    finally:
        for var, token in reversed(tokens):
            var.reset(token)


def context_ids(record: logging.LogRecord | None = None) -> dict[str, str]:
    """The ids known for ``record``: its own attributes (``extra=``) win over the context."""
    out = {}
    for name, var in _CONTEXT.items():
        value = getattr(record, name, None) if record is not None else None
        value = value or var.get()
        if value:
            out[name] = str(value)
    return out


class JsonFormatter(logging.Formatter):
    """``{"time", "level", "logger", "message", "pid", request_id?, job_id?, unit_id?,
    exc_info?, ...extra}`` on one line; ``exc_info`` is the formatted traceback."""

    def format(self, record: logging.LogRecord) -> str:
        out: dict[str, Any] = {
            "time": datetime.fromtimestamp(record.created, UTC).isoformat(
                timespec="milliseconds").replace("+00:00", "Z"),
            "level": record.levelname,
            "logger": record.name,
            "message": record.getMessage(),
            "pid": record.process,
        }
        out.update(context_ids(record))
        for key, value in record.__dict__.items():
            if key not in _STANDARD and key not in out and not key.startswith("_"):
                out[key] = value
        if record.exc_info:
            out["exc_info"] = self.formatException(record.exc_info)
        elif record.exc_text:
            out["exc_info"] = record.exc_text
        if record.stack_info:
            out["stack_info"] = self.formatStack(record.stack_info)
        return json.dumps(out, ensure_ascii=False, default=repr)


class TextFormatter(logging.Formatter):
    """``time level logger: message [request_id=… job_id=… unit_id=…]`` for a terminal."""

    def __init__(self) -> None:
        super().__init__("%(asctime)s %(levelname)-7s %(name)s: %(message)s")

    def format(self, record: logging.LogRecord) -> str:
        line = super().format(record)
        ids = context_ids(record)
        if not ids:
            return line
        head, sep, tail = line.partition("\n")  # the ids go on the message's own line
        return head + " [" + " ".join(f"{k}={v}" for k, v in ids.items()) + "]" + sep + tail


def formatter(fmt: str) -> logging.Formatter:
    if fmt not in LOG_FORMATS:
        raise ValueError(f"unknown log format {fmt!r}; use one of {LOG_FORMATS}")
    return JsonFormatter() if fmt == "json" else TextFormatter()


def setup_logging(fmt: str = "json", level: str | int = "INFO",
                  stream: TextIO | None = None) -> logging.Handler:
    """Make one stream handler (stderr by default) with ``fmt`` the root logger's only
    handler, at ``level``; loggers that propagate (all of ours, uvicorn's, Celery's under
    its ``setup_logging`` signal) write through it. Safe to call again (it replaces)."""
    handler = logging.StreamHandler(stream or sys.stderr)
    handler.setFormatter(formatter(fmt))
    root = logging.getLogger()
    for old in list(root.handlers):
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(level.upper() if isinstance(level, str) else level)
    for name in QUIET:
        logging.getLogger(name).setLevel(max(logging.WARNING, root.level))
    logging.captureWarnings(True)
    return handler
