"""The Runs page's player: the API gives a run's time line and its camera frame at a time (the last
frame at or before it), and in Chromium scrubbing the time line changes the camera frame shown."""

from __future__ import annotations

import cv2
import httpx
import numpy as np
import pytest

from controller.runtime.recording import Recorder
from tests.server.harness import VIEWER, auth, console_page, light_console
from tests.server.test_browser import CHROMIUM

FRAMES = 40  # one every 0.1 s, t = 0.0 .. 3.9 s


def _jpeg(k: int) -> bytes:
    img = np.zeros((60, 80, 3), np.uint8)
    img[:, 2 * k:2 * k + 2] = (255, 255, 255)  # a bright column that moves right with k
    return cv2.imencode(".jpg", img)[1].tobytes()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs")
    rec = Recorder(d, run_id="cam")
    for k in range(FRAMES):
        rec.image(0.1 * k, _jpeg(k), 80, 60)
        rec.write("/fov_metrics", 0.1 * k, {"t": 0.1 * k, "in_fov": k % 4 != 0, "angle_to_axis_deg": 0.2})
    rec.finish()
    return d


def test_timeline_and_frame_at_a_time(runs):
    with light_console(runs_dir=runs) as c, httpx.Client(base_url=c.url + "/api/v1", headers=auth(VIEWER)) as h:
        tl = h.get("/runs/cam/timeline").json()
        assert tl["t0"] == 0.0 and tl["t1"] == pytest.approx(3.9) and tl["frames"] == pytest.approx(
            [0.1 * k for k in range(FRAMES)])
        for t, k in ((0.0, 0), (0.25, 2), (1.0, 10), (99.0, FRAMES - 1)):
            r = h.get("/runs/cam/camera.jpg", params={"t": t})
            assert r.status_code == 200 and r.headers["content-type"] == "image/jpeg" and r.content == _jpeg(k), t
        for bad in ("-1", "nan", "inf", "x"):
            assert h.get("/runs/cam/camera.jpg", params={"t": bad}).status_code == 422, bad
        assert h.get("/runs/nope/camera.jpg").status_code == 404 and h.get("/runs/nope/timeline").status_code == 404
        assert h.get("/runs/cam/camera.jpg").status_code == 200  # t defaults to the start


@pytest.mark.slow  # a browser, like the other Chromium tests (make test runs it, make test-fast does not)
def test_scrubbing_the_timeline_changes_the_camera_frame(runs):
    from pathlib import Path

    from playwright.sync_api import expect

    assert Path(CHROMIUM).exists()
    with light_console(runs_dir=runs) as c, console_page(c.url, VIEWER) as (page, errors):
        page.goto(c.url + "/static/runs.html")
        expect(page.locator("tr[data-run=cam] td").nth(2)).to_have_text("0.750")  # in FoV 30 of 40
        page.get_by_test_id("open-cam").click()
        expect(page.get_by_test_id("player")).to_be_visible()

        def column() -> int:  # the image's bright column, from its decoded pixels
            page.wait_for_function("() => { const i = document.getElementById('run-camera');"
                                   " return i.complete && i.naturalWidth > 0; }")
            return page.evaluate("""() => { const i = document.getElementById('run-camera');
                const c = document.createElement('canvas'); c.width = i.naturalWidth; c.height = i.naturalHeight;
                const g = c.getContext('2d'); g.drawImage(i, 0, 0);
                const d = g.getImageData(0, 30, c.width, 1).data; let best = 0, col = -1;
                for (let x = 0; x < c.width; x++) if (d[4 * x] > best) { best = d[4 * x]; col = x; }
                return col; }""")

        for t, k in ((0.0, 0), (1.0, 10), (2.55, 25), (0.35, 3)):  # the last frame at or before t
            page.get_by_test_id("seek").fill(str(t))
            expect(page.get_by_test_id("seek-t")).to_have_text(f"{t:.2f} s")
            expect(page.locator("#run-camera")).to_have_attribute("src", f"/api/v1/runs/cam/camera.jpg?t={k / 10:.9f}")
            assert column() // 2 == k, (t, k)  # frame k's bright column is at 2k
        page.get_by_test_id("speed").select_option("5")
        page.get_by_test_id("play").click()
        expect(page.get_by_test_id("play")).to_have_text("play", timeout=15000)  # played to the end
        assert column() // 2 == FRAMES - 1 and errors == [], errors
