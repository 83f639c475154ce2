"""The console's Calibrate page: the API (operator role, capture refusals, calibrate, save) and in
Chromium: board views injected as the newest camera frame are detected, captured, calibrated, the
RMS shown and the saved camera_info read back. Its screenshot (test-artifacts/) is docs/console-calibrate.png."""

from __future__ import annotations

from pathlib import Path

import cv2
import httpx
import numpy as np
import pytest

from controller.calibration.board import Chessboard
from controller.calibration.sim_board import calibration_poses, render_board_views
from controller.rig.camera_info import load_camera_info
from tests.server.harness import OP1, VIEWER, auth, console_page, light_console
from tests.server.test_browser import ART, CHROMIUM

K = np.array([[800.0, 0.0, 322.0], [0.0, 806.0, 238.0], [0.0, 0.0, 1.0]])
D = np.array([-0.2, 0.05, 0.001, -0.0005, 0.0])
SIZE = (640, 480)
BOARD = Chessboard(9, 6, 0.02)
VIEWS = (0, 1, 2, 3, 4, 5, 6, 7)  # of sim_board's 15 calibration poses: 3x3 image spots, tilted ±30°


@pytest.fixture(scope="module")
def frames():
    poses = calibration_poses(BOARD, K, SIZE)
    imgs = render_board_views(BOARD, K, D, SIZE, [poses[i] for i in VIEWS])
    grey = np.full((SIZE[1], SIZE[0]), 110, np.uint8)
    return [cv2.imencode(".jpg", im, [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes() for im in [*imgs, grey]]


def _show(console, jpeg: bytes) -> None:
    """The frame as the newest camera frame, as the bus bridge hands it over."""
    console.app.state.frames.publish(jpeg, None)


def test_calibrate_api(tmp_path, frames):
    out = tmp_path / "cam.yaml"
    with light_console(calibration_out=out) as c, httpx.Client(base_url=c.url + "/api/v1", headers=auth(OP1)) as h:
        viewer = httpx.Client(base_url=c.url + "/api/v1", headers=auth(VIEWER))
        assert viewer.post("/calibrate/capture").status_code == 403 and viewer.get("/calibrate/detect").status_code == 403
        assert h.post("/calibrate/capture").json()["detail"] == "camera: no frame received yet"
        assert h.get("/calibrate/board").json()["board"] == {"kind": "chessboard", "cols": 9, "rows": 6, "square_m": 0.025,
                                                            "marker_m": None, "dictionary": "DICT_5X5_100"}
        r = h.put("/calibrate/board", json={"kind": "charuco", "cols": 8, "rows": 6, "square_m": 0.02, "marker_m": 0.03})
        assert r.status_code == 409 and "--marker: must be > 0 m and smaller than --square 0.02 m" in r.json()["detail"]
        assert h.put("/calibrate/board", json={"cols": 2, "rows": 6, "square_m": 0.02}).status_code == 422
        assert h.put("/calibrate/board", json={"cols": 9, "rows": 6, "square_m": 0.02}).json()["views"] == 0
        _show(c, frames[-1])
        r = h.post("/calibrate/capture")
        assert r.status_code == 409 and r.json()["detail"] == "no 9x6 chessboard in the newest frame"
        assert h.get("/calibrate/detect").json() == {"seq": 1, "width": 640, "height": 480, "found": False, "corners": []}
        _show(c, frames[0])
        det = h.get("/calibrate/detect").json()
        assert det["found"] and len(det["corners"]) == 54
        assert h.post("/calibrate/capture").json()["views"] == 1
        r = h.post("/calibrate/capture")
        assert r.status_code == 409 and r.json()["detail"].startswith("duplicate view (mean corner move 0.00 px from frame2")
        r = h.post("/calibrate/solve", json={})
        assert r.status_code == 409 and r.json()["detail"] == "1 view(s) captured, calibration needs at least 3"
        assert h.post("/calibrate/save").status_code == 409 and not out.exists()
        shown = h.get("/calibrate/frame.jpg")
        assert shown.content == frames[0] and shown.headers["x-frame-seq"] == "2"
        for _ in range(8):  # newer frames arrive and are shown: a capture of frame 2 now comes too late
            _show(c, frames[-1])
            h.get("/calibrate/detect")
        assert h.get("/calibrate/frame.jpg", params={"seq": 3}).content == frames[-1]
        assert h.get("/calibrate/frame.jpg", params={"seq": 2}).status_code == 409
        r = h.post("/calibrate/capture", params={"seq": 2})
        assert r.status_code == 409 and r.json()["detail"] == "frame 2 is not among the frames shown lately; capture again"
        _show(c, frames[1])
        for jpeg in frames[1:-1]:
            _show(c, jpeg)
            assert h.post("/calibrate/capture").status_code == 200
        cov = h.get("/calibrate/board").json()
        assert cov["views"] == len(VIEWS) and sum(map(sum, cov["counts"])) == 54 * len(VIEWS)
        res = h.post("/calibrate/solve", json={"radial": 2, "camera_name": "sim"}).json()
        assert abs(res["fx"] / 800 - 1) < 0.01 and abs(res["fy"] / 806 - 1) < 0.01 and 0 < res["rms_px"] < 0.5
        assert res["distortion"][4] == 0.0 and len(res["view_errors_px"]) == len(VIEWS)
        assert h.post("/calibrate/save").json() == {"path": str(out)}
        info = load_camera_info(out)
        assert info.camera_name == "sim" and info.fx == pytest.approx(res["fx"], rel=1e-12)
        y = h.get("/calibrate/camera_info.yaml")
        assert y.headers["content-type"].startswith("application/x-yaml") and y.text == out.read_text()
        assert h.delete("/calibrate/captures").json()["views"] == 0
        assert h.get("/calibrate/camera_info.yaml").status_code == 409
    with light_console() as c, httpx.Client(base_url=c.url + "/api/v1", headers=auth(OP1)) as h:
        r = h.post("/calibrate/save")
        assert r.status_code == 409 and "no calibration_out file configured" in r.json()["detail"]


@pytest.mark.slow  # a browser, like the other Chromium tests
def test_calibrate_page_in_chromium(tmp_path, frames):
    from playwright.sync_api import expect

    assert Path(CHROMIUM).exists()
    out = tmp_path / "camera_info.yaml"
    with light_console(calibration_out=out) as c, console_page(c.url, OP1, {"width": 1280, "height": 860}) as (page, errors):
        page.goto(c.url + "/")
        expect(page.get_by_test_id("calibrate-link")).to_have_attribute("href", "/static/calibrate.html")
        _show(c, frames[-1])
        page.goto(c.url + "/static/calibrate.html")
        expect(page.get_by_test_id("cal-detect")).to_have_text("no board in view")
        page.get_by_test_id("cal-capture").click()
        expect(page.get_by_test_id("cal-message")).to_have_text("no 9x6 chessboard in the newest frame")
        page.locator("#b-square").fill("20")
        page.get_by_test_id("cal-set-board").click()
        expect(page.get_by_test_id("cal-message")).to_have_text("board set")
        for k, jpeg in enumerate(frames[:-1], start=1):
            _show(c, jpeg)
            expect(page.get_by_test_id("cal-detect")).to_have_attribute("data-seq", str(c.app.state.frames.seq))
            expect(page.get_by_test_id("cal-detect")).to_have_text("board found: 54 corners")
            page.get_by_test_id("cal-capture").click()
            expect(page.get_by_test_id("cal-views")).to_have_text(str(k))
        cells = page.get_by_test_id("cal-coverage").locator("td")
        expect(cells).to_have_count(12)
        counts = [int(t) for t in cells.all_inner_texts()]
        assert sum(counts) == 54 * len(VIEWS) and sum(n > 0 for n in counts) >= 10
        page.get_by_test_id("cal-solve").click()
        expect(page.get_by_test_id("cal-rms")).to_contain_text(f"px over {len(VIEWS)} views")
        rms = float(page.get_by_test_id("cal-rms").inner_text().split()[0])
        assert 0 < rms < 0.5
        page.get_by_test_id("cal-save").click()
        expect(page.get_by_test_id("cal-message")).to_have_text(f"saved {out}")
        info = load_camera_info(out)
        assert abs(info.fx / 800 - 1) < 0.01 and abs(info.fy / 806 - 1) < 0.01
        assert f"{info.fx:.2f}, {info.fy:.2f} px" == page.get_by_test_id("cal-f").inner_text()
        _show(c, frames[3])  # a board in view for the picture
        expect(page.get_by_test_id("cal-detect")).to_have_attribute("data-seq", str(c.app.state.frames.seq))
        expect(page.get_by_test_id("cal-detect")).to_have_text("board found: 54 corners")
        ART.mkdir(exist_ok=True)
        page.screenshot(path=str(ART / "console-calibrate.png"))  # docs/console-calibrate.png is a copy
        assert errors == []


def test_calibrate_api_with_a_charuco_board():
    from tests.calibration.test_charuco import TARGET, charuco_views

    views = [cv2.imencode(".jpg", im, [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes() for im in charuco_views()[:8]]
    with light_console() as c, httpx.Client(base_url=c.url + "/api/v1", headers=auth(OP1)) as h:
        board = {"kind": "charuco", "cols": TARGET.cols, "rows": TARGET.rows, "square_m": TARGET.square_m,
                 "marker_m": TARGET.marker_m, "dictionary": TARGET.dictionary}
        assert h.put("/calibrate/board", json=board).json()["board"] == board
        for k, img in enumerate(views, start=1):
            _show(c, img)
            det = h.get("/calibrate/detect").json()
            assert det["found"] and 24 <= len(det["corners"]) <= 35
            assert h.post("/calibrate/capture", params={"seq": det["seq"]}).json()["views"] == k
        res = h.post("/calibrate/solve", json={"radial": 2}).json()
        assert abs(res["fx"] / 800 - 1) < 0.01 and abs(res["fy"] / 806 - 1) < 0.01 and res["rms_px"] < 0.3
