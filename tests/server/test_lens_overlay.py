"""The console's camera overlays through the lens: the real-FoV rectangle and the θ_safe cone, defined
in undistorted pixels, drawn where the distorted image shows them (server/overlays.py, GET /config's
lens_overlay, camera.js), checked against cv2.projectPoints and on the page's canvas."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import httpx
import numpy as np
import pytest

from controller.kinematics.camera import THETA_SAFE_RAD, Intrinsics
from controller.kinematics.distortion import undistort_pixels
from controller.rig.camera_info import camera_info_from_intrinsics, write_camera_info
from server.overlays import OUTLINE_SAMPLES, fov_outline, lens_overlay, safe_cone_outline
from tests.rig_variant import paper_rig_variant
from tests.server.harness import OP1, VIEWER, auth, console_page, light_console
from tests.server.test_browser import CHROMIUM

LENS = Intrinsics(width=640, height=480, fx=800.0, fy=806.0, cx=322.0, cy=238.0, fov_width=400, fov_height=300,
                  distortion=(-0.2, 0.05, 0.001, -0.0005, 0.0))


def _project(pinhole_px, K: Intrinsics) -> np.ndarray:
    """OpenCV's projection of the rays through pinhole pixels: where the lens images them [px]."""
    p = np.asarray(pinhole_px, float)
    rays = np.stack([(p[:, 0] - K.cx) / K.fx, (p[:, 1] - K.cy) / K.fy, np.ones(len(p))], axis=1)
    out, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K.matrix, np.array(K.distortion))
    return out.reshape(-1, 2)


def test_overlay_points_are_the_lens_image_of_the_pinhole_outlines():
    ov = lens_overlay(LENS)
    fov, cone = np.array(ov["fov"]), np.array(ov["cone"])
    assert fov.shape == (4 * OUTLINE_SAMPLES, 2) and cone.shape == (4 * OUTLINE_SAMPLES, 2)
    np.testing.assert_allclose(fov, _project(fov_outline(LENS), LENS), atol=0.006)  # rounded to 0.01 px
    np.testing.assert_allclose(cone, _project(safe_cone_outline(LENS), LENS), atol=0.006)
    # undistorted back, the drawn points lie on the rectangle's edges and the cone's ellipse
    u = undistort_pixels(fov, LENS.matrix, LENS.distortion) - [LENS.cx, LENS.cy]
    edge = np.minimum(np.abs(np.abs(u[:, 0]) - 200), np.abs(np.abs(u[:, 1]) - 150))
    assert edge.max() < 0.01 and np.abs(u).max(axis=0) == pytest.approx([200, 150], abs=0.01)
    c = undistort_pixels(cone, LENS.matrix, LENS.distortion) - [LENS.cx, LENS.cy]
    r = math.tan(THETA_SAFE_RAD)
    np.testing.assert_allclose(np.hypot(c[:, 0] / (LENS.fx * r), c[:, 1] / (LENS.fy * r)), 1.0, atol=1e-3)
    # barrel (k1 < 0): the top-left corner (322 - 200, 238 - 150) is drawn 4.79 px nearer the centre
    corner = fov[0] - [LENS.cx, LENS.cy]
    assert np.linalg.norm([-200, -150]) - np.linalg.norm(corner) == pytest.approx(4.79, abs=0.01)
    assert lens_overlay(Intrinsics(width=640, height=480, fx=800.0, fy=806.0, cx=322.0, cy=238.0, fov_width=400,
                                   fov_height=300)) is None  # a pinhole: the page draws its rectangle and ellipse


THETA_SAFE_DEG = 8.0  # the test rig's (the paper's 0.55° is an 8 px circle on this camera)


def _rig(folder: Path, camera_info: str) -> Path:
    """The paper's rig with this 640x480 camera: its camera_info, a 400x300 px real FoV, θ_safe 8°."""
    return paper_rig_variant(folder / "lens.toml", ('"cameras/paper_camera_info.yaml"', f'"{camera_info}"'),
                             ("fov_width_px = 1150", "fov_width_px = 400"), ("fov_height_px = 750", "fov_height_px = 300"),
                             ("theta_safe_deg = 0.55", f"theta_safe_deg = {THETA_SAFE_DEG}"))


@pytest.fixture
def lens_rig(tmp_path) -> Path:
    write_camera_info(camera_info_from_intrinsics(LENS, "lens"), tmp_path / "lens.yaml")
    return _rig(tmp_path, "lens.yaml")


def test_config_serves_the_overlay_of_the_rig_camera(lens_rig):
    with light_console(rig=lens_rig) as c:
        cfg = httpx.get(c.url + "/api/v1/config", headers=auth(VIEWER)).json()
    assert cfg["image"] == {"width": 640, "height": 480} and cfg["focal_length_px"] == {"fx": 800.0, "fy": 806.0}
    assert cfg["real_fov"] == {"width": 400, "height": 300} and cfg["theta_safe_deg"] == pytest.approx(THETA_SAFE_DEG)
    assert cfg["lens_overlay"] == lens_overlay(LENS, math.radians(THETA_SAFE_DEG))
    with light_console() as c:
        cfg = httpx.get(c.url + "/api/v1/config", headers=auth(VIEWER)).json()
        assert cfg["lens_overlay"] is None and cfg["image"] == {"width": 1920, "height": 1080}


def test_server_refuses_a_rig_it_cannot_draw_with(lens_rig, capsys):
    from controller.cli import main

    (lens_rig.parent / "bad.yaml").write_text((lens_rig.parent / "lens.yaml").read_text().replace("plumb_bob", "rational_polynomial"))
    rc = main(["server", "--rig", str(_rig(lens_rig.parent, "bad.yaml")), "--port", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("fovcam server: --rig: ") and "rational_polynomial" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.slow  # a browser, like the other Chromium tests
def test_console_draws_the_fov_rectangle_through_the_lens(lens_rig):
    assert Path(CHROMIUM).exists()
    ov = lens_overlay(LENS, math.radians(THETA_SAFE_DEG))
    pinhole = fov_outline(LENS)
    with light_console(rig=lens_rig) as c, console_page(c.url, OP1, {"width": 1280, "height": 800}) as (page, _):
        page.goto(c.url + "/", wait_until="domcontentloaded")
        page.wait_for_function("() => { const c = document.getElementById('overlay');"
                               " return c.width > 0 && c.getContext('2d').getImageData(0, 0, c.width, c.height)"
                               ".data.some((v, i) => i % 4 === 1 && v > 150); }")

        def green(points) -> list[bool]:  # the canvas at full-resolution image pixels (column, row)
            return page.evaluate("""(pts) => { const c = document.getElementById('overlay');
                const g = c.getContext('2d'), sx = c.width / 640, sy = c.height / 480;
                return pts.map(([x, y]) => { const d = g.getImageData(Math.round(x * sx), Math.round(y * sy), 1, 1).data;
                  return d[1] > 150 && d[0] < 120 && d[3] > 0; }); }""", points)

        mids = [k * OUTLINE_SAMPLES + OUTLINE_SAMPLES // 2 for k in range(4)]  # the middle of each edge
        assert all(green([ov["fov"][k] for k in mids]))  # the curve is drawn where the lens puts the edges
        assert not any(green([pinhole[k].tolist() for k in (0, OUTLINE_SAMPLES, 2 * OUTLINE_SAMPLES)]))
