"""Browser sessions: a token is exchanged once (``GET /?token=`` or ``POST /api/v1/login``) for a
random server-side session id, which is all the cookie holds. The raw token is never valid as a
cookie value, and logout revokes the session here, not only in the browser.

Ids: 32 random bytes (``secrets.token_urlsafe``), kept only as their SHA-256 (a leaked memory dump
or timing of the dict lookup says nothing usable about a live id). A session lasts ``ttl_s`` [s]
from login (absolute, no renewal); at most ``max_sessions`` are kept, the oldest dropped first.
"""

from __future__ import annotations

import hashlib
import secrets
import threading
import time
from collections import OrderedDict

COOKIE = "fovcam_session"


def _key(sid: str) -> bytes:
    return hashlib.sha256(sid.encode("utf-8", "replace")).digest()


class Sessions:
    """Session id -> principal, thread-safe. ``clock`` [s] is monotonic time (tests pass a fake)."""

    def __init__(self, ttl_s: float, max_sessions: int, clock=time.monotonic):
        self.ttl_s, self.max_sessions, self.clock = ttl_s, max_sessions, clock
        self._items: OrderedDict[bytes, tuple[object, float]] = OrderedDict()
        self._lock = threading.Lock()

    def create(self, who) -> str:
        """A new session for ``who`` (a :class:`server.auth.Principal`); returns its id."""
        sid = secrets.token_urlsafe(32)
        with self._lock:
            self._items[_key(sid)] = (who, self.clock() + self.ttl_s)
            while len(self._items) > self.max_sessions:
                self._items.popitem(last=False)
        return sid

    def get(self, sid: str | None):
        """The principal of a live session, else None (an expired one is dropped)."""
        if not sid or len(sid) > 128:
            return None
        k = _key(sid)
        with self._lock:
            item = self._items.get(k)
            if item is None:
                return None
            if self.clock() > item[1]:
                del self._items[k]
                return None
            return item[0]

    def revoke(self, sid: str | None) -> bool:
        """End a session; True if it was live."""
        if not sid:
            return False
        with self._lock:
            return self._items.pop(_key(sid), None) is not None

    def __len__(self) -> int:
        return len(self._items)


def cookie_kwargs(request, ttl_s: float) -> dict:
    """``Response.set_cookie`` arguments: HttpOnly, SameSite=Strict, path ``/``, ``Max-Age`` [s], and
    ``Secure`` when the request came over HTTPS (directly or ``X-Forwarded-Proto: https``)."""
    proto = request.headers.get("x-forwarded-proto", "").split(",")[0].strip().lower()
    secure = request.url.scheme == "https" or proto == "https"
    return dict(httponly=True, samesite="strict", path="/", secure=secure, max_age=int(ttl_s))
