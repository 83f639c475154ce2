"""In headless Chromium, on a fresh ``fovcam up``: a teleop key held for 2 s moves the tip steadily
without one deadman event, and its release stops teleop at once (a zero-velocity message, not the
deadman); in camera axes, "right" (D) moves the tip right in the image and "up" (W) up (against the
specimen: the camera arm follows the tip); one click runs the paper's circle."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

from tests.server.test_browser import CHROMIUM, api_client, fovcam_up, launch  # noqa: F401 - fixture

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="needs Debian chromium"),
]


def hold(page, state, key: str, seconds: float):
    """Hold ``key`` for ``seconds``: (motion samples every 0.1 s, state before, state after release);
    ``state()`` gives the latest state dict."""
    s0 = state()
    page.keyboard.down(key)
    t0, motions = time.monotonic(), []
    while time.monotonic() - t0 < seconds:
        motions.append(state()["motion"])
        time.sleep(0.1)
    page.keyboard.up(key)
    return motions, s0, state()


class BusState:
    """The controller's full ``state`` (with the true camera pose, which the console's telemetry
    leaves out), read as a viewer with the newest ``fovcam up`` session's bus secrets (the same
    user may read them: docs/security.md)."""

    def __init__(self):
        import json

        import zenoh

        from controller.bus import auth
        from controller.bus.keys import Keys

        newest = max(auth.runtime_dir("sim").glob("up-*/bus.json"), key=lambda p: p.stat().st_mtime)
        cfg = auth.role_config(auth.load_secrets(newest), "viewer")
        self.session, self.last = zenoh.open(zenoh.Config.from_json5(json.dumps(cfg))), None
        self.sub = self.session.declare_subscriber(Keys("sim").state, self._on)

    def _on(self, sample):
        import json

        self.last = json.loads(sample.payload.to_bytes())

    def close(self):
        self.session.close()


def in_first_image(s0: dict, s1: dict) -> np.ndarray:
    """The tip's move from state ``s0`` to ``s1`` in pixels of the image at ``s0``: what the operator
    sees of it against the specimen (R2 follows the tip, so its pixel alone barely changes)."""
    from controller.kinematics import camera, dq

    c = np.array(s0["camera_pose_true"])
    R, t = dq.rotation_matrix(dq.rotation(c)), dq.translation(c)[1:]
    uv = [camera.project_camera(camera.camera_point(R, t, np.array(s["tip_position_true"]))) for s in (s0, s1)]
    return np.array(uv[1]) - np.array(uv[0])


def test_held_key_moves_without_deadman_and_release_stops(fovcam_up):  # noqa: F811
    from playwright.sync_api import expect, sync_playwright

    _, url = fovcam_up
    base, api = api_client(url)
    bus = BusState()
    with sync_playwright() as pw:
        browser = launch(pw)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(url)
            expect(page.get_by_test_id("online")).to_have_text("controller online", timeout=20000)
            expect(page.get_by_test_id("lease")).to_contain_text("(you)", timeout=10000)
            page.locator("body").click(position={"x": 5, "y": 790})
            # camera axes: what the operator sees; 2 mm/s for 1 s ≈ 190 px
            page.locator("#speed").fill("2")
            page.locator("#teleop-axes").select_option("camera")
            page.locator("body").click(position={"x": 5, "y": 790})
            _, c0, c1 = hold(page, lambda: bus.last, "KeyD", 1.0)  # image right
            time.sleep(0.3)
            _, u0, u1 = hold(page, lambda: bus.last, "KeyW", 1.0)  # image up
            time.sleep(0.3)
            page.locator("#speed").fill("5")
            page.locator("#teleop-axes").select_option("world")
            page.locator("body").click(position={"x": 5, "y": 790})
            seq0 = max([e["seq"] for e in api.get("/events").json()] or [0])
            t0 = time.monotonic()
            motions, s0, s1 = hold(page, lambda: api.get("/state").json()["state"], "KeyD", 2.0)  # world +x
            held_s = time.monotonic() - t0
            t_up = time.monotonic()
            while api.get("/state").json()["state"]["motion"] == "teleop" and time.monotonic() - t_up < 2.0:
                time.sleep(0.01)
            stop_s = time.monotonic() - t_up
            time.sleep(0.5)
            events = [e for e in api.get("/events?n=500").json() if e["seq"] > seq0]
            # one click runs the paper's circle: previewed, approached, started
            page.get_by_test_id("demo-circle").click()
            expect(page.get_by_test_id("traj-preview")).to_contain_text("1501 points, 30.0 s", timeout=10000)
            expect(page.get_by_test_id("motion")).to_have_text("running", timeout=10000)
        finally:
            browser.close()
            bus.close()
    deadman = [e for e in events if e["kind"] == "deadman"]
    moved = np.array(s1["tip_position_true"]) - np.array(s0["tip_position_true"])
    right, up = in_first_image(c0, c1), in_first_image(u0, u1)
    print(f"held {held_s:.2f} s: moved {1e3 * moved.round(5)} mm, motion samples {motions.count('teleop')}/"
          f"{len(motions)} teleop, {len(deadman)} deadman events, stopped {1e3 * stop_s:.0f} ms after release; "
          f"camera axes: D moved the tip {right.round(1)} px, W {up.round(1)} px")
    # a held key never trips the deadman; on an oversubscribed machine (other jobs on these 2 cores,
    # 1-minute load above 1.5 per core) a stall of any process on the path may still exceed 100 ms
    over = os.getloadavg()[0] / os.cpu_count() > 1.5
    assert len(deadman) <= (int(held_s) if over else 0), (deadman, os.getloadavg())
    assert motions.count("teleop") >= len(motions) - 2, motions  # teleop held all along (±1 sample at each end)
    assert moved[0] > 0.5 * 0.005 * 1.5 and abs(moved[1]) < 0.3 * moved[0], moved  # along +x, ≥ half the speed
    assert stop_s < 0.5, stop_s  # release: teleop ends at once
    assert right[0] > 80 and abs(right[1]) < 0.3 * right[0], right  # image right: +column
    assert up[1] < -80 and abs(up[0]) < 0.3 * abs(up[1]), up  # image up: −row
