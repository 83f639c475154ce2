"""Bearer-token auth with roles, cookie login for the browser, and the single operator lease.

Roles, weakest first: ``viewer`` (read-only), ``operator`` (commands; motion commands need the
lease), ``admin`` (operator + may break someone else's lease). Tokens come from
``FOVCAM_TOKENS_FILE`` (JSON ``[{"token": "...", "role": "viewer", "name": "alice"}, ...]``) and/or
``FOVCAM_OPERATOR_TOKEN`` / ``FOVCAM_VIEWER_TOKEN`` / ``FOVCAM_ADMIN_TOKEN``. A request presents
``Authorization: Bearer <token>`` or the HttpOnly session cookie :data:`COOKIE`, which holds a
random server-side session id (:mod:`server.sessions`), never the token: ``GET /?token=`` or
``POST /api/v1/login`` exchange a token for a session, ``POST /api/v1/logout`` revokes it. The
cookie is what ``<img>`` MJPEG, WebSockets and ``/viser/`` use; requests it authenticates must
also pass the origin check (:mod:`server.origin`).
"""

from __future__ import annotations

import json
import os
import secrets
import threading
import time
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, HTTPException, Request, WebSocket
from fastapi.security import APIKeyCookie, HTTPBearer

from server.sessions import COOKIE, Sessions, cookie_kwargs

ROLES = ("viewer", "operator", "admin")


@dataclass(frozen=True)
class Principal:
    """Who is calling: ``name`` (lease identity) and ``role``."""

    name: str
    role: str

    def at_least(self, role: str) -> bool:
        return ROLES.index(self.role) >= ROLES.index(role)


def load_tokens(env: dict | None = None) -> dict[str, tuple[str, str]]:
    """token -> (role, name) from the token file and the environment variables."""
    env = os.environ if env is None else env
    out: dict[str, tuple[str, str]] = {}
    path = env.get("FOVCAM_TOKENS_FILE")
    if path:
        for i, e in enumerate(json.loads(open(path).read())):
            role = e.get("role")
            if role not in ROLES or not isinstance(e.get("token"), str) or len(e["token"]) < 16:
                raise ValueError(f"{path}[{i}]: need token (>= 16 chars) and role in {ROLES}")
            out[e["token"]] = (role, str(e.get("name") or f"{role}-{i}"))
    for role in ROLES:
        tok = env.get(f"FOVCAM_{role.upper()}_TOKEN")
        if tok:
            out[tok] = (role, role)
    return out


class TokenAuth:
    """Constant-time lookup of presented tokens; cookie sessions in ``sessions``."""

    def __init__(self, tokens: dict[str, tuple[str, str]], sessions: Sessions | None = None):
        self.tokens = dict(tokens)
        self.sessions = sessions or Sessions(ttl_s=12 * 3600.0, max_sessions=256)

    def check(self, token: str | None) -> Principal | None:
        if not token:
            return None
        for known, (role, name) in self.tokens.items():
            if secrets.compare_digest(known.encode(), token.encode()):
                return Principal(name, role)
        return None

    def from_conn(self, conn: Request | WebSocket) -> Principal | None:
        h = conn.headers.get("authorization", "")
        if h.lower().startswith("bearer "):
            return self.check(h[7:].strip())
        return self.sessions.get(conn.cookies.get(COOKIE))

    def open_session(self, request: Request, response, who: Principal) -> None:
        """Set the session cookie of a new session for ``who`` (whose token was just checked)."""
        sid = self.sessions.create(who)
        response.set_cookie(COOKIE, sid, **cookie_kwargs(request, self.sessions.ttl_s))

    def close_session(self, request: Request, response) -> bool:
        """Revoke the request's session server-side and clear the cookie; True if one was live."""
        response.delete_cookie(COOKIE, path="/")
        return self.sessions.revoke(request.cookies.get(COOKIE))


class Lease:
    """The one operator lease: held by a name until released or ``ttl_s`` [s] without renewal."""

    def __init__(self, ttl_s: float):
        self.ttl_s = ttl_s
        self.holder: str | None = None
        self.expires = 0.0
        self._lock = threading.Lock()

    def current(self) -> str | None:
        with self._lock:
            if self.holder is not None and time.monotonic() > self.expires:
                self.holder = None
            return self.holder

    def acquire(self, who: Principal, force: bool = False) -> tuple[bool, str | None]:
        """Take or renew; returns (ok, holder). ``force`` (admin only) breaks another's lease."""
        holder = self.current()
        with self._lock:
            if holder not in (None, who.name) and not (force and who.at_least("admin")):
                return False, holder
            self.holder, self.expires = who.name, time.monotonic() + self.ttl_s
            return True, who.name

    def renew(self, who: Principal) -> None:
        with self._lock:
            if self.holder == who.name:
                self.expires = time.monotonic() + self.ttl_s

    def release(self, who: Principal) -> bool:
        holder = self.current()
        with self._lock:
            if holder is not None and (holder == who.name or who.at_least("admin")):
                self.holder = None
                return True
            return False

    def info(self) -> dict:
        holder = self.current()
        return {
            "holder": holder,
            "expires_in_s": max(0.0, self.expires - time.monotonic()) if holder else None,
        }


# ---------------------------------------------------------------- FastAPI dependencies
# The two schemes only document the API (OpenAPI "security"); TokenAuth.from_conn does the check.
BEARER = HTTPBearer(auto_error=False, description="a token of role viewer, operator or admin")
COOKIE_AUTH = APIKeyCookie(
    name=COOKIE, auto_error=False, description="session id set by GET /?token= or POST /api/v1/login"
)


def principal(
    request: Request,
    _bearer: Annotated[object, Depends(BEARER)] = None,
    _cookie: Annotated[object, Depends(COOKIE_AUTH)] = None,
) -> Principal:
    """Any valid token (viewer and up); 401 otherwise."""
    p = request.app.state.auth.from_conn(request)
    if p is None:
        raise HTTPException(
            401,
            "missing or invalid token (Authorization: Bearer <token> or login cookie)",
            headers={"WWW-Authenticate": "Bearer"},
        )
    return p


def operator(p: Annotated[Principal, Depends(principal)]) -> Principal:
    """Role operator or admin; 401 without a token, 403 for viewers."""
    if not p.at_least("operator"):
        raise HTTPException(403, f"role {p.role!r} is read-only: this needs role 'operator'")
    return p


Viewer = Annotated[Principal, Depends(principal)]  # a route parameter: any valid token
Operator = Annotated[Principal, Depends(operator)]  # a route parameter: role operator or admin


def lease_holder(request: Request, p: Annotated[Principal, Depends(operator)]) -> Principal:
    """An operator who holds the lease (renewed by this call); 409 when someone else holds it."""
    lease: Lease = request.app.state.lease
    holder = lease.current()
    if holder != p.name:
        raise HTTPException(
            409,
            f"lease: held by {holder!r}"
            if holder
            else "lease: not held; take it with POST /api/v1/lease first",
        )
    lease.renew(p)
    return p
