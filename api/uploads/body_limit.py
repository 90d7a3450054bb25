"""A cap on the body of every request that is not a streamed upload.

FastAPI reads a JSON body whole, and before the dependencies run — so before the API key
is checked. Without a cap, anyone could make the server buffer gigabytes. The upload
routes stream their multipart bodies through :mod:`api.uploads.multipart` with their own
limits and are left alone here; every other body is refused past
``TRANSIENT_MAX_JSON_BYTES``: at once when its Content-Length says so, or as soon as
the bytes received pass the cap (a chunked body).
"""

from __future__ import annotations

import json
import re

from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.errors import PROBLEM_JSON

#: routes whose bodies are streamed (and capped) by the multipart parser
STREAMED = re.compile(r"^/(v1/(datasets/[^/]+/(recordings|import)|"
                      r"models/[^/]+/versions/[^/]+/detect)|datasets/import)$")


class BodyLimit:
    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    def _too_large(self) -> str:
        return f"the request body is larger than {self.max_bytes} bytes"

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or STREAMED.match(scope["path"]):
            await self.app(scope, receive, send)
            return
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.max_bytes:
            await _problem(send, 413, self._too_large())
            return
        received = 0

        async def limited() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:
                    # FastAPI re-raises an HTTPException met while reading the body
                    raise HTTPException(413, self._too_large())
            return message

        await self.app(scope, limited, send)


async def _problem(send: Send, status: int, detail: str) -> None:
    body = json.dumps({"type": "about:blank", "title": "Payload too large", "status": status,
                       "detail": detail}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", PROBLEM_JSON.encode()),
                            (b"content-length", str(len(body)).encode()),
                            (b"connection", b"close")]})
    await send({"type": "http.response.body", "body": body})
