"""End to end in headless Chromium (Debian's, via Playwright): ``fovcam up`` → token URL → camera,
3D view, telemetry → a circle at z = 0 refused (the z range named) → the paper's circle relative to
the tip uploaded as CSV → start → in-FoV ratio climbs → Space e-stop → motion stops. Screenshots go
to ``test-artifacts/``."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.server.harness import REPO, free_port

CHROMIUM = "/usr/bin/chromium"
ART = REPO / "test-artifacts"
VIEWER_TOKEN = "e2e-remote-viewer-token-42"
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="needs Debian chromium"),
]


@pytest.fixture
def fovcam_up(tmp_path, request):
    """``fovcam up`` on free ports; ``--camera synthetic`` (light) unless the test is parametrised
    indirectly with other arguments (``[]``: the default pipeline)."""
    extra = getattr(request, "param", ["--camera", "synthetic"])
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("FOVCAM_OPERATOR_TOKEN", "FOVCAM_VIEWER_TOKEN", "FOVCAM_TOKENS_FILE")
    }
    env.update(
        FOVCAM_ZENOH_ENDPOINT=f"tcp/127.0.0.1:{free_port()}",
        FOVCAM_RUNS_DIR=str(tmp_path / "runs"),
        FOVCAM_VIEWER_TOKEN=VIEWER_TOKEN,
        PYTHONUNBUFFERED="1",
    )
    port = free_port()
    p = subprocess.Popen(
        [sys.executable, "-m", "controller.cli", "up", "--port", str(port), *extra],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=(tmp_path / "up.log").open("w"),  # both children's logs, for the failure messages
        text=True,
    )
    url, deadline = None, time.monotonic() + 90
    while time.monotonic() < deadline and p.poll() is None:
        line = p.stdout.readline()
        if line.startswith("Console: "):
            url = line.split(" ", 1)[1].strip()
            break
    assert url and url.startswith(f"http://127.0.0.1:{port}/?token="), url
    yield p, url
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(30)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


BROWSER_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking"]


def launch(pw):
    """Debian's Chromium, headless, with the flags this machine needs."""
    return pw.chromium.launch(executable_path=CHROMIUM, args=BROWSER_ARGS)


def api_client(url: str):
    """``(base URL, httpx client of /api/v1 with the operator's token)`` from ``fovcam up``'s link."""
    import httpx

    base, token = url.split("/?token=")
    return base, httpx.Client(base_url=base + "/api/v1", headers={"Authorization": f"Bearer {token}"}, timeout=10)


def _image_std(png: bytes) -> float:
    import numpy as np
    from PIL import Image

    return float(np.asarray(Image.open(io.BytesIO(png)).convert("L"), float).std())


def test_console_end_to_end(fovcam_up, tmp_path):
    from playwright.sync_api import expect, sync_playwright

    from server.trajectories import circle_csv

    proc, url = fovcam_up
    ART.mkdir(exist_ok=True)
    csv = tmp_path / "circle.csv"  # relative to the tip: a 4 cm circle through where the tip is
    csv.write_text(circle_csv(radius=0.04, period=30.0, center=(-0.04, 0.0, 0.0)))
    at_z0 = tmp_path / "circle_z0.csv"  # a world-frame circle on the table: outside the workspace
    at_z0.write_text(circle_csv(radius=0.04, period=30.0, center=(0.0, 0.0, 0.0)))
    with sync_playwright() as pw:
        browser = pw.chromium.launch(
            executable_path=CHROMIUM,
            args=[
                "--no-sandbox",
                "--disable-gpu",
                "--disable-background-networking",
                "--enable-unsafe-swiftshader",  # WebGL for the 3D view's tab
                "--use-angle=swiftshader",
            ],
        )
        try:
            page = browser.new_page(viewport={"width": 1600, "height": 1100})
            errors = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(url)
            assert "token" not in page.url  # the one-time token became a cookie and left the address bar
            expect(page.locator("#app")).to_be_visible(timeout=15000)
            expect(page.get_by_test_id("online")).to_have_text("controller online", timeout=15000)
            expect(page.get_by_test_id("lease")).to_contain_text("(you)", timeout=10000)

            # camera frames arrive and change
            def cam_hash():
                return page.evaluate("""() => { const i = document.getElementById('camera');
                    if (!i.naturalWidth) return null; const c = document.createElement('canvas');
                    c.width = i.naturalWidth; c.height = i.naturalHeight; const g = c.getContext('2d');
                    g.drawImage(i, 0, 0); const d = g.getImageData(0, 0, c.width, c.height).data;
                    let h = 0; for (let k = 0; k < d.length; k += 97) h = (h * 31 + d[k]) >>> 0;
                    return [c.width, c.height, h]; }""")

            page.wait_for_function("document.getElementById('camera').naturalWidth > 0", timeout=15000)
            h1 = cam_hash()
            time.sleep(0.5)
            h2 = cam_hash()
            assert h1[0] > 0 and h1[1] > 0 and h1[2] != h2[2], (h1, h2)

            # this browser draws WebGL in software: the console starts with the 3D view off and says why
            expect(page.get_by_test_id("scene-note")).to_contain_text("software", timeout=5000)
            assert page.evaluate("document.getElementById('viser').hidden") is True
            # the 3D view itself renders (WebGL through SwiftShader): a non-uniform image, in a tab of its
            # own (its software rendering would starve this one's controls on 2 cores)
            scene = browser.new_page(viewport={"width": 800, "height": 600})
            scene.goto(url.split("?")[0] + "?token=" + VIEWER_TOKEN)  # a viewer's cookie
            scene.goto(url.split("/?")[0] + page.locator("#viser").get_attribute("data-src"))
            expect(scene.locator("canvas").first).to_be_visible(timeout=30000)
            time.sleep(2.0)
            assert _image_std(scene.screenshot()) > 5.0
            scene.close()

            # the page took its constants from GET /api/v1/config (teleop cap) and labels units right
            assert page.locator("#speed").get_attribute("max") == "10"
            expect(page.locator("#plot-grid")).to_contain_text("lengths [mm]")
            expect(page.locator("#numbers")).to_contain_text("θ_safe 0.55°")

            # telemetry numbers change
            t1 = float(page.get_by_test_id("t").inner_text())
            time.sleep(0.6)
            assert float(page.get_by_test_id("t").inner_text()) > t1
            page.screenshot(path=str(ART / "console-idle.png"), full_page=True)

            # a world-frame circle at z = 0 is refused, naming the workspace's z range
            assert page.get_by_test_id("run-ratio").inner_text() == "–"
            page.get_by_test_id("traj-file").set_input_files(str(at_z0))
            page.get_by_test_id("traj-upload").click()
            expect(page.get_by_test_id("traj-preview")).to_contain_text("outside workspace [0.1, 0.2] m", timeout=10000)
            expect(page.get_by_test_id("traj-start")).to_be_disabled()
            # upload the circle relative to the tip through the UI, check the preview, start it
            page.get_by_test_id("traj-frame").select_option("tip")
            page.get_by_test_id("traj-file").set_input_files(str(csv))
            page.get_by_test_id("traj-upload").click()
            expect(page.get_by_test_id("traj-preview")).to_contain_text("601 points, 30.0 s", timeout=10000)
            expect(page.get_by_test_id("traj-preview")).to_contain_text("relative to the tip at")
            expect(page.get_by_test_id("traj-start")).to_be_enabled(timeout=5000)
            page.get_by_test_id("traj-start").click()
            try:
                expect(page.get_by_test_id("motion")).to_have_text("running", timeout=10000)
            except AssertionError as e:  # say why: the start's reply and the controller's events
                events = page.evaluate("fetch('/api/v1/events').then((r) => r.text())")
                log = (tmp_path / "up.log").read_text()[-3000:]
                raise AssertionError(f"{e}\ncmd-msg: {page.locator('#cmd-msg').inner_text()!r}\n"
                                     f"lease: {page.get_by_test_id('lease').inner_text()!r}\nevents: {events[-1500:]}"
                                     f"\nlog: {log}") from e

            # the in-FoV ratio of this run appears and its sample count climbs
            page.wait_for_function(
                "document.querySelector('[data-testid=run-ratio]').textContent.endsWith('%')", timeout=10000
            )
            n1 = int(page.locator("#v-run-samples").inner_text().strip("(").split()[0])
            time.sleep(3.0)
            n2 = int(page.locator("#v-run-samples").inner_text().strip("(").split()[0])
            ratio = float(page.get_by_test_id("run-ratio").inner_text().rstrip("%"))
            assert n2 > n1 + 3 and 0.0 < ratio <= 100.0, (
                n1,
                n2,
                ratio,
            )  # 2 shared cores + SwiftShader: rate varies
            page.screenshot(path=str(ART / "console-running.png"), full_page=True)

            # at 1280×800 with motion running, E-STOP stays at the right end of the top bar
            page.set_viewport_size({"width": 1280, "height": 800})
            time.sleep(0.5)
            box = page.get_by_test_id("estop-button").bounding_box()
            bar = page.locator("#statusbar").bounding_box()
            assert box["y"] < bar["y"] + 12 and box["x"] + box["width"] > 1280 - 20, (box, bar)
            # ? shows the shortcuts, Esc hides them; the bar (and its E-STOP) stays above the overlay
            page.keyboard.press("?")
            expect(page.get_by_test_id("help")).to_be_visible()
            expect(page.get_by_test_id("help")).to_contain_text("Space")
            page.keyboard.press("Escape")
            expect(page.get_by_test_id("help")).to_be_hidden()
            page.screenshot(path=str(ART / "console-1280.png"))
            page.set_viewport_size({"width": 1600, "height": 1100})

            # Space = e-stop; motion stops and the status says so
            page.locator("body").click(position={"x": 5, "y": 1090})
            page.keyboard.press("Space")
            expect(page.get_by_test_id("estop")).to_have_text("E-STOP LATCHED", timeout=5000)
            expect(page.get_by_test_id("motion")).to_have_text("stopped", timeout=5000)
            time.sleep(0.5)
            tip1, t1 = page.get_by_test_id("tip").inner_text(), float(page.get_by_test_id("t").inner_text())
            time.sleep(1.0)
            assert page.get_by_test_id("tip").inner_text() == tip1
            assert float(page.get_by_test_id("t").inner_text()) > t1 + 0.5  # telemetry still live
            page.screenshot(path=str(ART / "console-estop.png"), full_page=True)
            assert not errors, errors

            # a remote read-only viewer sees the same live console, knows who holds control, cannot act
            viewer = browser.new_context(viewport={"width": 1400, "height": 900}).new_page()
            viewer.goto(url.split("?")[0] + "?token=" + VIEWER_TOKEN)
            expect(viewer.locator("#v-me")).to_have_text("viewer (viewer)", timeout=15000)
            expect(viewer.get_by_test_id("lease")).to_have_text("operator", timeout=10000)
            expect(viewer.get_by_test_id("estop")).to_have_text("E-STOP LATCHED", timeout=10000)
            assert "viewer" in viewer.evaluate("document.body.className")
            for sel in ("#traj-upload", "#traj-start", "#m-stop", "#estop-reset", "#lease-take", "#estop", "#mode"):
                expect(viewer.locator(sel)).to_be_disabled()  # a viewer sees disabled controls
            code = viewer.evaluate("fetch('/api/v1/estop/reset', {method: 'POST'}).then((r) => r.status)")
            assert code == 403
            # closing tabs (camera stream, telemetry and viser WebSockets open) logs no traceback
            viewer.close()
            page.close()
            time.sleep(1.5)
            log = (tmp_path / "up.log").read_text()
            assert "Traceback" not in log, log[log.find("Traceback") - 200:][:3000]
        finally:
            browser.close()
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(30) == 0
