"""In headless Chromium, a fresh ``fovcam up`` with its defaults runs the paper's pipeline: within
20 s the console shows rendered microscope frames and says the U-Net tracks them, and within 10 s of
the first frame the U-Net finds the tip; the 3D view (which this machine's browser draws in software)
starts off, says why, and can be switched on. (The tracker's rate is a benchmark's figure: ``python -m
bench pipeline``, docs/bench.md.)"""

from __future__ import annotations

import io
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.server.test_browser import ART, CHROMIUM, api_client, fovcam_up, launch  # noqa: F401 - fixture

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="needs Debian chromium"),
]


@pytest.mark.parametrize("fovcam_up", [[]], indirect=True)  # no --camera: the default
def test_default_up_shows_rendered_frames_tracked_by_the_unet(fovcam_up):  # noqa: F811
    from playwright.sync_api import expect, sync_playwright

    _, url = fovcam_up
    base, api = api_client(url)
    t0 = time.monotonic()
    with sync_playwright() as pw:
        browser = launch(pw)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(url)
            expect(page.get_by_test_id("source")).to_have_text("render camera, unet tracker, sim robots",
                                                             timeout=20000)
            page.wait_for_function("document.getElementById('camera').naturalWidth > 0", timeout=20000)
            # the tip is asked for at least once, and for up to 10 s after the console's first frame:
            # on a loaded CI host the browser alone can take 20 s to start (the first CI failure: the
            # poll's 20 s from t0 had passed before the frame arrived, so it never asked)
            shown = time.monotonic() - t0
            deadline, tip = time.monotonic() + 10.0, None
            while True:
                tip = api.get("/state").json()["tip"]
                if (tip and tip["visible"]) or time.monotonic() > deadline:
                    break
                time.sleep(0.2)
            elapsed = time.monotonic() - t0
            # this machine's browser draws WebGL in software, on the cores the vision process needs: the
            # console starts with the 3D view off and says why
            viser = "[document.getElementById('viser').getAttribute('src'), document.getElementById('viser').hidden]"
            scene_default = page.evaluate(viser)
            note = page.get_by_test_id("scene-note").inner_text()
            without_scene = api.get("/health").json()["tracker_rate_hz"]
            ART.mkdir(exist_ok=True)
            page.screenshot(path=str(ART / "console-pipeline.png"))
            label = page.locator("#v-tracker").inner_text()
            health = api.get("/health").json()
            jpeg = api.get("/camera/latest.jpg").content
            # ticked, it loads, and this browser's choice is kept
            page.get_by_test_id("scene-on").check()
            scene_on = page.evaluate(viser + ".concat([localStorage.getItem('fovcam.scene')])")
        finally:
            browser.close()
    print(f"first frame in the console {shown:.1f} s after start, tip found by the U-Net {elapsed:.1f} s after "
          f"start: {tip}; console: tracker {label}, "
          f"health: tracker {health['tracker_rate_hz']} Hz, camera {health['camera_rate_hz']} fps; "
          f"tracker {without_scene} Hz without the 3D view; 3D view by default {scene_default}, ticked {scene_on}")
    assert tip and tip["visible"] and tip["confidence"] > 0.5, tip  # the U-Net found the tip in time
    assert label.startswith("unet ") and health["tracker"] == "unet" and health["camera"] == "render"
    assert health["tracker_rate_hz"] > 0 and health["camera_rate_hz"] > 0
    # off by default in a software-rendering browser (what that frees is the benchmark's figure, bench
    # pipeline, not a timed assertion here: a full suite's load on these 2 cores moved it 14-26 Hz)
    assert scene_default == ["about:blank", True] and "software" in note, (scene_default, note)
    assert scene_on[0].startswith("/viser/") and scene_on[1:] == [False, "on"], scene_on
    img = np.asarray(Image.open(io.BytesIO(jpeg)).convert("RGB"), float)
    spread = float(np.abs(img[..., 0] - img[..., 2]).mean())
    assert img.std() > 30.0 and spread > 20.0, (img.std(), spread)  # a coloured specimen (the grey
    # synthetic pattern: std 15, channel spread 0.5)
