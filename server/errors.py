"""Error answers that name the field and never echo the bad input.

FastAPI's own 422 echoes the input (a 400-digit number comes back whole; ``1e400`` parsed to
``inf`` could not even be written as JSON and became a 500) and its 400 for a body it cannot parse
says only "There was an error parsing the body". Here: 422 keeps FastAPI's shape
(``detail: [{type, loc, msg}]``, what the OpenAPI schema promises) with ``msg`` one line starting
with the field (``body.linear[0]: ...``) and no ``input`` / ``ctx``; the unparseable body is 400
``body: not valid JSON (<reason>)``.
"""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException

PARSE_ERROR = "There was an error parsing the body"


def field_name(loc) -> str:
    """``("body", "linear", 0)`` -> ``body.linear[0]``."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "request"


def clean(errors) -> list[dict]:
    """FastAPI validation errors without ``input``/``ctx``, ``msg`` prefixed by the field (≤ 300 chars)."""
    out = []
    for e in errors:
        loc = [p if isinstance(p, (int, str)) else str(p) for p in e.get("loc", ())]
        msg = f"{field_name(loc)}: {e.get('msg', 'invalid')}".replace("\n", " ")[:300]
        out.append({"type": str(e.get("type", "value_error")), "loc": loc, "msg": msg})
    return out


async def on_validation_error(_: Request, exc: RequestValidationError) -> JSONResponse:
    return JSONResponse({"detail": clean(exc.errors())}, status_code=422)


async def on_http_error(request: Request, exc: HTTPException):
    cause = exc.__cause__
    if exc.status_code == 400 and exc.detail == PARSE_ERROR and isinstance(cause, ValueError):
        reason = str(cause).split(";")[0][:200]  # e.g. "Exceeds the limit (4300 digits) for integer ..."
        exc = HTTPException(400, f"body: not valid JSON ({reason})")
    return await http_exception_handler(request, exc)


def install(app: FastAPI) -> None:
    app.add_exception_handler(RequestValidationError, on_validation_error)
    app.add_exception_handler(HTTPException, on_http_error)
