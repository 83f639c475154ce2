"""Console hardening against a real uvicorn on a free loopback port (no controller: a fake bridge):
origin checks (HTTP + WebSocket), streaming body limit, slow-client timeouts."""

from __future__ import annotations

import contextlib
import select
import socket
import threading
import time

import httpx
import pytest
import websockets.sync.client as wsc
from websockets.exceptions import InvalidStatus

from server.origin import normalize, parse_allowed, refusal
from tests.server.harness import OP1, auth, light_console

ALLOWED = "https://console.lab:8443"
UPLOAD_LIMIT = 4 * 1024 * 1024


@pytest.fixture(scope="module")
def console():
    with light_console(
        allowed_origins=parse_allowed(ALLOWED + "/"),
        max_body_bytes=UPLOAD_LIMIT,
        header_timeout_s=0.5,
        body_timeout_s=0.5,
        keep_alive_s=1,
    ) as c:
        yield c


@contextlib.contextmanager
def _session(console):
    """An httpx client logged in by cookie as alice (the lease released)."""
    with httpx.Client(base_url=console.url, timeout=10) as c:
        assert c.post("/api/v1/login", json={"token": OP1}).status_code == 200  # no cookie yet: no Origin
        c.delete("/api/v1/lease", headers=auth(OP1))
        yield c


def test_origin_rules_are_pure_and_name_the_origin():
    assert normalize("HTTP://Example.COM:80/x") == "http://example.com"
    assert normalize("https://h:8443") == "https://h:8443" and normalize("null") is None
    with pytest.raises(ValueError, match="FOVCAM_ALLOWED_ORIGINS: 'ftp://x'"):
        parse_allowed("https://ok, ftp://x")
    h = {"host": "127.0.0.1:8000", "cookie": "fovcam_session=abc"}
    own = {**h, "origin": "http://127.0.0.1:8000"}
    assert refusal("http", "POST", own, "http", (), "fovcam_session") is None
    why = refusal("http", "POST", {**h, "origin": "http://127.0.0.1:9999"}, "http", (), "fovcam_session")
    assert "'http://127.0.0.1:9999'" in why and "http://127.0.0.1:8000" in why
    assert "missing" in refusal("http", "DELETE", h, "http", (), "fovcam_session")
    assert refusal("http", "GET", {**h, "origin": "http://evil"}, "http", (), "fovcam_session") is None
    bearer = {**h, "origin": "http://evil", "authorization": "Bearer x"}
    assert refusal("websocket", "GET", bearer, "ws", (), "fovcam_session") is None
    behind_tls = {**h, "origin": "https://127.0.0.1:8000", "x-forwarded-proto": "https"}
    assert refusal("http", "POST", behind_tls, "http", (), "fovcam_session") is None
    referer = {**h, "referer": "http://127.0.0.1:8000/index.html?x=1"}
    assert refusal("http", "POST", referer, "http", (), "fovcam_session") is None


def test_cookie_mutations_need_the_console_origin(console):
    own = console.url
    with _session(console) as c:
        r = c.post("/api/v1/lease", headers={"Origin": "http://127.0.0.1:1"})
        assert r.status_code == 403 and "'http://127.0.0.1:1'" in r.json()["detail"], r.text
        r = c.post("/api/v1/estop", headers={"Origin": "null"})
        assert r.status_code == 403 and "'null'" in r.json()["detail"]
        r = c.post("/api/v1/estop")  # the cookie but no Origin / Referer
        assert r.status_code == 403 and "origin: missing" in r.json()["detail"]
        r = c.post("/api/v1/estop", headers={"Referer": "http://localhost.evil:80/page"})
        assert r.status_code == 403 and "localhost.evil" in r.json()["detail"]
        assert console.app.state.lease.current() is None
        assert [n for n, _ in console.app.state.bridge.sent if n != "lease"] == []
        assert c.post("/api/v1/lease", headers={"Origin": own}).json()["holder"] == "alice"
        assert c.post("/api/v1/estop", headers={"Referer": own + "/"}).status_code == 200
        assert c.post("/api/v1/estop", headers={"Origin": ALLOWED}).status_code == 200  # the setting
        assert c.delete("/api/v1/lease", headers={"Origin": own}).status_code == 200
    # a bearer token is not sent by browsers on their own: no origin check
    r = httpx.post(console.url + "/api/v1/estop", headers={**auth(OP1), "Origin": "http://evil.example"})
    assert r.status_code == 200


@pytest.mark.parametrize("path", ["/api/v1/ws", "/viser"])
def test_websockets_need_the_console_origin(console, path):
    with _session(console) as c:
        cookie = "; ".join(f"{k}={v}" for k, v in c.cookies.items())
    url = console.url.replace("http", "ws") + path
    for bad in ("http://127.0.0.1:1", None):
        with pytest.raises(InvalidStatus) as e:
            wsc.connect(url, origin=bad, additional_headers={"Cookie": cookie}, open_timeout=5).close()
        assert e.value.response.status_code == 403
        assert (repr(bad) if bad else "origin: missing").encode() in e.value.response.body
    if path == "/api/v1/ws":  # the console's own origin, and a bearer token from anywhere
        with wsc.connect(url, origin=console.url, additional_headers={"Cookie": cookie}) as ws:
            assert ws.recv(timeout=5)
        with wsc.connect(url, origin="http://evil.example", additional_headers=auth(OP1)) as ws:
            assert ws.recv(timeout=5)


def _rss_kib() -> int:
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def _chunked_upload(url: str, total: int, headers: dict) -> tuple[httpx.Response, int, int, float]:
    """POST ``total`` bytes in 1 MiB chunks (chunked encoding); (response, bytes the client got to
    send, peak RSS growth of this process (server + client) [KiB], seconds)."""
    chunk, sent, peak, stop = b"x" * (1 << 20), [0], [0], threading.Event()
    base = _rss_kib()

    def sample():
        while not stop.is_set():
            peak[0] = max(peak[0], _rss_kib() - base)
            time.sleep(0.01)

    def body():
        for _ in range(total // len(chunk)):
            sent[0] += len(chunk)
            yield chunk

    t = threading.Thread(target=sample, daemon=True)
    t.start()
    t0 = time.monotonic()
    try:
        r = httpx.post(url, content=body(), headers=headers, timeout=30)
    finally:
        stop.set()
        t.join()
    return r, sent[0], peak[0], time.monotonic() - t0


@pytest.mark.parametrize(
    "path,total,limit,headers",
    [
        ("/api/v1/login", 512 << 20, 64 * 1024, {"Content-Type": "application/json"}),  # anonymous
        ("/api/v1/trajectories", 64 << 20, UPLOAD_LIMIT, {**auth(OP1), "Content-Type": "text/csv"}),
    ],
)
def test_chunked_body_over_the_limit_is_413_and_not_buffered(console, path, total, limit, headers):
    r, sent, peak_kib, dt = _chunked_upload(console.url + path, total, headers)
    print(f"{path}: {total >> 20} MiB offered, {sent >> 20} MiB sent, RSS +{peak_kib} KiB, {dt:.2f} s")
    assert r.status_code == 413 and f"limit of {limit} bytes" in r.json()["detail"], r.text
    assert r.headers["connection"] == "close"
    assert peak_kib < 100 * 1024 and dt < 20
    assert sent < total  # the server stopped reading: the client could not push it all


def test_declared_content_length_over_the_limit_is_413_before_reading(console):
    r = httpx.post(console.url + "/api/v1/login", content=b"{}" * 40000, headers={"Content-Type": "x"})
    assert r.status_code == 413 and "80000 bytes exceed the limit of 65536 bytes" in r.json()["detail"]


def _raw(console, data: bytes = b"") -> socket.socket:
    s = socket.create_connection(("127.0.0.1", int(console.url.rsplit(":", 1)[1])), timeout=5)
    s.sendall(data)
    return s


def _read_all(s: socket.socket, timeout_s: float = 5.0) -> bytes:
    s.settimeout(timeout_s)
    out = b""
    while chunk := s.recv(65536):
        out += chunk
    return out


def test_slow_headers_get_408_and_the_connection_closes(console):
    s = _raw(console, b"GET /api/v1/health HTTP/1.1\r\nHost: x\r\n")
    t0, resp = time.monotonic(), b""
    s.settimeout(0.1)
    with s:
        for b in b"X-Slow: " + b"a" * 100:  # one byte per 0.1 s: never a complete header block
            # once the server has answered, stop sending: a byte sent to the socket it has closed makes it
            # reset the connection, and the reset can throw away the answer before it is read
            if select.select([s], [], [], 0)[0]:
                break
            try:
                s.send(bytes([b]))
            except OSError:
                break
            try:
                chunk = s.recv(65536)
            except TimeoutError:
                continue
            resp += chunk
            break  # the answer has begun (or the connection closed): the rest is read below
        resp += _read_all(s, 2)
    dt = time.monotonic() - t0
    assert resp.startswith(b"HTTP/1.1 408") and b"headers: not complete within 0.5 s" in resp, resp
    assert 0.4 < dt < 2.0, dt


def test_slow_body_gets_408(console):
    head = (
        b"POST /api/v1/login HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
        b"Content-Length: 100\r\n\r\n"
    )
    t0 = time.monotonic()
    with _raw(console, head + b'{"token": ') as s:
        resp = _read_all(s)
    dt = time.monotonic() - t0
    assert resp.startswith(b"HTTP/1.1 408") and b"body: not complete within 0.5 s" in resp, resp
    assert 0.4 < dt < 2.0, dt


def test_oversized_headers_400_and_idle_keep_alive_closed(console):
    big = b"GET /api/v1/health HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * 32768
    with _raw(console, big + b"\r\n\r\n") as s:  # complete at once: the console counts it
        resp = _read_all(s)
        assert resp.startswith(b"HTTP/1.1 431") and b"exceed the limit of 16384 bytes" in resp, resp
    with _raw(console, big) as s:  # still incomplete beyond 16 KiB: h11 refuses it
        assert _read_all(s).startswith(b"HTTP/1.1 400")
    with _raw(console, b"GET /api/v1/health HTTP/1.1\r\nHost: x\r\n\r\n") as s:
        t0 = time.monotonic()
        resp = _read_all(s)  # returns when the server closes the idle connection
        dt = time.monotonic() - t0
    assert resp.startswith(b"HTTP/1.1 200") and 0.8 < dt < 2.5, (resp[:40], dt)
