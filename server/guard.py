"""ASGI middleware in front of every route: origin check, streaming body-size limit, body timeout.

- **Origin** (HTTP and WebSocket): :func:`server.origin.refusal`; refused with HTTP 403 and
  ``{"detail": "origin: ..."}`` (a WebSocket handshake gets the same 403 through the ASGI
  ``websocket.http.response`` extension, else it is closed with code 1008 before accept).
- **Header size** [bytes]: request target + headers above ``settings.max_header_bytes``: 431 (h11
  refuses a header block still incomplete beyond that size with 400, :mod:`server.serve`).
- **Body size** [bytes]: ``Content-Length`` above the limit is answered 413 before the app runs;
  a chunked body is counted as its ``http.request`` messages arrive and the app's next read raises
  413 once the count passes the limit, so at most limit + one chunk (≤ 64 KiB in uvicorn) is ever
  buffered. Limit: ``settings.max_body_bytes`` for ``POST /api/v1/trajectories``,
  ``settings.max_command_body_bytes`` for every other route.
- **Body time** [s]: the whole body must arrive within ``settings.body_timeout_s`` of the request's
  headers, else 408. Reads after the body is complete (disconnect polling) are not timed.

Refusals carry ``Connection: close``: the server stops reading the rest of the body.
"""

from __future__ import annotations

import asyncio
import json

from starlette.exceptions import HTTPException

from server import origin

UPLOAD_PATHS = frozenset({"/api/v1/trajectories"})


class BodyRefused(HTTPException):
    """413 / 408 raised from ``receive``; FastAPI passes HTTPException through its body parsing."""

    def __init__(self, status: int, detail: str):
        super().__init__(status, detail, headers={"Connection": "close"})


def body_limit(settings, path: str) -> int:
    """The body limit [bytes] of a request to ``path``."""
    return settings.max_body_bytes if path in UPLOAD_PATHS else settings.max_command_body_bytes


def content_length(headers: dict[str, str]) -> int | None:
    v = headers.get("content-length", "")
    return int(v) if v.isdigit() else None


async def respond(send, status: int, detail: str, websocket: bool = False) -> None:
    """A JSON ``{"detail": ...}`` response that closes the connection (or a WebSocket denial)."""
    body = json.dumps({"detail": detail}).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    kind = "websocket.http.response" if websocket else "http.response"
    if not websocket:
        headers.append((b"connection", b"close"))
    await send({"type": f"{kind}.start", "status": status, "headers": headers})
    await send({"type": f"{kind}.body", "body": body})


class _Body:
    """Counts one request's body bytes against ``limit`` until ``deadline`` (loop time [s])."""

    def __init__(self, receive, limit: int, timeout_s: float):
        self.receive, self.limit, self.timeout_s = receive, limit, timeout_s
        self.deadline = asyncio.get_running_loop().time() + timeout_s
        self.seen, self.done, self.refused = 0, False, None

    async def __call__(self):
        if self.refused is not None:
            raise self.refused
        if self.done:
            return await self.receive()
        try:
            async with asyncio.timeout_at(self.deadline):  # no task per read (asyncio.wait_for makes one)
                msg = await self.receive()
        except TimeoutError:
            self.refused = BodyRefused(408, f"body: not complete within {self.timeout_s:g} s")
            raise self.refused from None
        if msg["type"] != "http.request":
            self.done = True
            return msg
        self.seen += len(msg.get("body", b""))
        if self.seen > self.limit:
            self.refused = BodyRefused(413, f"body: larger than the limit of {self.limit} bytes")
            raise self.refused
        self.done = not msg.get("more_body", False)
        return msg


class Guard:
    """The middleware; ``settings`` gives limits, timeouts and ``allowed_origins``."""

    def __init__(self, app, settings, cookie_name: str):
        self.app, self.settings, self.cookie_name = app, settings, cookie_name

    async def __call__(self, scope, receive, send):
        kind = scope["type"]
        if kind not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        why = origin.refusal(
            kind,
            scope.get("method", "GET"),
            headers,
            scope.get("scheme", "http"),
            self.settings.allowed_origins,
            self.cookie_name,
        )
        if why is not None:
            if kind == "http":
                return await respond(send, 403, why)
            if "websocket.http.response" in scope.get("extensions", {}):
                return await respond(send, 403, why, websocket=True)
            return await send({"type": "websocket.close", "code": 1008, "reason": why[:120]})
        if kind == "websocket":
            return await self.app(scope, receive, send)
        size = len(scope.get("raw_path") or b"") + sum(len(k) + len(v) + 4 for k, v in scope["headers"])
        if size > self.settings.max_header_bytes:
            limit = self.settings.max_header_bytes
            return await respond(send, 431, f"headers: {size} bytes exceed the limit of {limit} bytes")
        limit = body_limit(self.settings, scope["path"])
        n = content_length(headers)
        if n is not None and n > limit:
            return await respond(send, 413, f"body: {n} bytes exceed the limit of {limit} bytes")
        started = False

        async def send_(msg):
            nonlocal started
            started = started or msg["type"] == "http.response.start"
            await send(msg)

        try:
            await self.app(scope, _Body(receive, limit, self.settings.body_timeout_s), send_)
        except BodyRefused as e:
            if started:
                raise
            await respond(send, e.status_code, e.detail)
