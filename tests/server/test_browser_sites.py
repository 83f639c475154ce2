"""In headless Chromium: a page of the same site (127.0.0.1, another port) and one of another site
(localhost) try the console behind a logged-in operator's back, with the operator's session cookie
in the browser. Neither takes the lease, latches the e-stop or opens the telemetry WebSocket; the
console's only TCP listener is its own port (viser is on a Unix socket behind ``/viser/``)."""

from __future__ import annotations

import http.server
import json
import os
import threading
from pathlib import Path

import pytest

from tests.procs import descendants
from tests.server.harness import free_port
from tests.server.test_browser import CHROMIUM, api_client, fovcam_up, launch  # noqa: F401 - fixture

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="needs Debian chromium"),
]

ATTACK = """<!doctype html><script>
const target = "%s", out = {};
async function post(path) {
  try { await fetch(target + path, {method: "POST", mode: "no-cors", credentials: "include"}); return "sent"; }
  catch (e) { return "error " + e; }
}
(async () => {
  out.lease = await post("/api/v1/lease");
  out.estop = await post("/api/v1/estop");
  out.ws = await new Promise((done) => {
    const ws = new WebSocket(target.replace("http", "ws") + "/api/v1/ws"); let n = 0;
    ws.onmessage = () => { n += 1; };
    ws.onopen = () => setTimeout(() => done("open, " + n + " messages"), 1500);
    ws.onerror = () => done("refused");
    setTimeout(() => done("timeout, " + n + " messages"), 5000);
  });
  document.title = "done"; window.result = out;
})();
</script>"""


class _Page(http.server.BaseHTTPRequestHandler):
    body = b""

    def do_GET(self):  # noqa: N802 - http.server's name
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.end_headers()
        self.wfile.write(self.body)

    def log_message(self, *a):
        pass


def serve_page(html: str) -> tuple[http.server.HTTPServer, int]:
    handler = type("Page", (_Page,), {"body": html.encode()})
    srv = http.server.HTTPServer(("127.0.0.1", free_port()), handler)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    return srv, srv.server_address[1]


def tcp_listeners(pids: set[int]) -> set[int]:
    """TCP ports in LISTEN held by ``pids`` (from /proc: socket inodes of their fds)."""
    inodes = set()
    for pid in pids:
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
                if link.startswith("socket:["):
                    inodes.add(link[8:-1])
        except OSError:
            continue
    ports = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            f = line.split()
            if f[3] == "0A" and f[9] in inodes:
                ports.add(int(f[1].rsplit(":", 1)[1], 16))
    return ports


def test_other_pages_cannot_act_for_the_operator(fovcam_up):  # noqa: F811
    from playwright.sync_api import sync_playwright

    proc, url = fovcam_up
    base, api = api_client(url)
    with sync_playwright() as pw:
        browser = launch(pw)
        try:
            ctx = browser.new_context()
            r = ctx.request.post(base + "/api/v1/login", data=json.dumps({"token": url.split("/?token=")[1]}),
                                 headers={"Content-Type": "application/json"})
            assert r.ok and any(c["name"] == "fovcam_session" for c in ctx.cookies())  # the operator is logged in
            assert ctx.request.get(base + "/api/v1/me").json()["role"] == "operator"  # the cookie works
            assert api.get("/me").json()["lease"]["holder"] is None
            results = {}
            for site, host in (("same-site", "127.0.0.1"), ("cross-site", "localhost")):
                srv, port = serve_page(ATTACK % base)
                try:
                    page = ctx.new_page()
                    page.goto(f"http://{host}:{port}/")
                    page.wait_for_function("document.title === 'done'", timeout=20000)
                    results[site] = page.evaluate("window.result")
                    page.close()
                finally:
                    srv.shutdown()
            state = api.get("/state").json()["state"]
            me = api.get("/me").json()
        finally:
            browser.close()
    for site, res in results.items():
        assert res["lease"] == "sent" and res["estop"] == "sent", (site, res)  # the requests did go out...
        assert res["ws"] == "refused", (site, res)  # ...but no WebSocket opened
    assert me["lease"]["holder"] is None, me  # ...and neither POST took effect
    assert state["estop"] is False, state
    # the only TCP port of the console (and of anything it started) is its own
    console = [p for p in descendants(proc.pid) if "server" in Path(f"/proc/{p}/cmdline").read_text().split("\0")]
    assert console and tcp_listeners({q for p in console for q in descendants(p)}) == {int(base.rsplit(":", 1)[1])}
