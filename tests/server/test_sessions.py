"""The URL token is exchanged once for a server-side session: clean URL, HttpOnly + SameSite=Strict
(+ Secure behind HTTPS) cookie holding a random id, the raw token not valid as a cookie, logout
revokes the session server-side."""

from __future__ import annotations

import httpx

from server.auth import Principal
from server.sessions import COOKIE, Sessions
from tests.server.harness import OP1, VIEWER, light_console


def test_sessions_expire_revoke_and_evict():
    now = [0.0]
    s = Sessions(ttl_s=10.0, max_sessions=2, clock=lambda: now[0])
    a, b = Principal("a", "operator"), Principal("b", "viewer")
    sa, sb = s.create(a), s.create(b)
    assert len(sa) >= 43 and sa != sb and s.get(sa) == a and s.get(sb) == b
    assert s.get("") is None and s.get(None) is None and s.get("x" * 1000) is None
    sc = s.create(b)  # a third: the oldest (a's) is dropped
    assert s.get(sa) is None and s.get(sc) == b and len(s) == 2
    assert s.revoke(sb) and not s.revoke(sb) and s.get(sb) is None
    now[0] = 10.5
    assert s.get(sc) is None and len(s) == 0  # 10 s after login: expired


def test_url_token_becomes_a_session_and_logout_revokes_it():
    with light_console() as c:
        with httpx.Client(base_url=c.url, timeout=5) as h:
            r = h.get(f"/?token={OP1}", follow_redirects=False)
            assert r.status_code == 303 and r.headers["location"] == "/"
            assert r.headers["referrer-policy"] == "no-referrer" and r.headers["cache-control"] == "no-store"
            set_cookie = r.headers["set-cookie"].lower()
            assert "httponly" in set_cookie and "samesite=strict" in set_cookie and "secure" not in set_cookie
            sid = h.cookies[COOKIE]
            assert sid != OP1 and OP1 not in r.headers["set-cookie"] and len(sid) >= 43
            assert h.get("/api/v1/me").json()["name"] == "alice"
            assert h.get("/", follow_redirects=False).status_code == 200  # the clean URL serves the page
            r = h.post("/api/v1/logout", headers={"Origin": c.url})
            assert r.status_code == 200 and 'fovcam_session=""' in r.headers["set-cookie"]
        # the revoked id is dead server-side even if a client kept it
        assert httpx.get(c.url + "/api/v1/me", cookies={COOKIE: sid}).status_code == 401
        # the raw token is not a cookie value
        assert httpx.get(c.url + "/api/v1/me", cookies={COOKIE: OP1}).status_code == 401
        assert httpx.get(c.url + "/api/v1/me", cookies={"fovcam_token": OP1}).status_code == 401
        assert httpx.get(c.url + "/?token=wrong", follow_redirects=False).headers.get("set-cookie") is None
        # POST /login: same exchange; Secure when the request came over HTTPS (a TLS proxy says so)
        tls = {"X-Forwarded-Proto": "https"}
        r = httpx.post(c.url + "/api/v1/login", json={"token": VIEWER}, headers=tls)
        assert r.status_code == 200 and "; secure" in r.headers["set-cookie"].lower()
        assert VIEWER not in r.headers["set-cookie"]
        sid = r.cookies[COOKIE]
        assert httpx.get(c.url + "/api/v1/me", cookies={COOKIE: sid}).json()["role"] == "viewer"
        r = httpx.get(c.url + f"/?token={VIEWER}", headers=tls, follow_redirects=False)
        assert "; secure" in r.headers["set-cookie"].lower()
