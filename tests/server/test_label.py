"""The Label page: its API (folders, images, a tip or "absent" saved at once to labels.coco.json; reads
any token, writes operator; only plain folders and images inside the labels directory) and, in Chromium,
click the tip on one image, mark the next absent with the A key, undo and redo, and read the COCO file."""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import httpx
import numpy as np
import pytest

from controller.tracker.coco import LABELS_FILE, Label, load_labels
from tests.server.harness import OP1, VIEWER, auth, console_page, light_console
from tests.server.test_browser import CHROMIUM

W, H = 1920, 1080  # shown scaled down in the page: the click is mapped through the displayed scale


def _frame(k: int) -> np.ndarray:
    img = np.full((H, W, 3), 60 + 10 * k, np.uint8)
    cv2.line(img, (300 + 100 * k, 100), (900 + 50 * k, 700), (200, 200, 210), 18)  # a shaft-like bar
    return img


@pytest.fixture
def labels_dir(tmp_path):
    d = tmp_path / "frames" / "rec1"
    d.mkdir(parents=True)
    for k in range(4):
        cv2.imwrite(str(d / f"t{k:06d}.000000.jpg"), _frame(k))
    (tmp_path / "frames" / "empty").mkdir()
    (tmp_path / "frames" / "link").symlink_to(d)
    os.symlink(d / "t000000.000000.jpg", d / "t000009.000000.jpg")  # a symlinked image: never served
    return tmp_path


def test_api(labels_dir):
    folder = labels_dir / "frames" / "rec1"
    with light_console(runs_dir=labels_dir) as c, httpx.Client(base_url=c.url + "/api/v1") as h:
        assert h.get("/label/folders").status_code == 401
        assert h.get("/label/folders", headers=auth(VIEWER)).json() == [
            {"name": "rec1", "images": 4, "labelled": 0, "absent": 0}]  # no empty folder, no symlink
        d = h.get("/label/folders/rec1", headers=auth(VIEWER)).json()
        assert [r["file"] for r in d["image_list"]] == [f"t{k:06d}.000000.jpg" for k in range(4)]
        r = h.get("/label/folders/rec1/images/t000001.000000.jpg", headers=auth(VIEWER))
        assert r.status_code == 200 and r.headers["content-type"] == "image/jpeg"
        assert r.content == (folder / "t000001.000000.jpg").read_bytes()
        url = "/label/folders/rec1/images/t000001.000000.jpg"
        assert h.put(url, json={"label": [10, 20]}, headers=auth(VIEWER)).status_code == 403
        assert h.put(url, json={"label": [10.5, 20.25]}, headers=auth(OP1)).json() == {
            "name": "rec1", "images": 4, "labelled": 1, "absent": 0}
        assert h.put("/label/folders/rec1/images/t000002.000000.jpg", json={"label": "absent"},
                     headers=auth(OP1)).json()["absent"] == 1
        assert load_labels(folder) == {"t000001.000000.jpg": Label(W, H, (10.5, 20.25)),
                                       "t000002.000000.jpg": Label(W, H, None)}
        for bad, text in (([1.0], "label"), ([W + 1.0, 5.0], f"body.label: tip (1921, 5) is outside the {W}×{H} image"), ("gone", "label"),
                          ([float("nan"), 1], "label")):
            r = h.put(url, content=json.dumps({"label": bad}), headers={**auth(OP1), "Content-Type": "application/json"})
            assert r.status_code == 422 and text in r.text, (bad, r.text)
        for p in ("/label/folders/link", "/label/folders/nope", "/label/folders/..",
                  "/label/folders/rec1/images/t000009.000000.jpg", "/label/folders/rec1/images/labels.coco.json",
                  "/label/folders/rec1/images/..%2F..%2Fx.jpg"):
            assert h.get(p, headers=auth(VIEWER)).status_code == 404, p
        assert h.put("/label/folders/rec1/images/t000009.000000.jpg", json={"label": "absent"},
                     headers=auth(OP1)).status_code == 404
        assert h.delete(url, headers=auth(OP1)).json()["labelled"] == 1
        assert list(load_labels(folder)) == ["t000002.000000.jpg"]
    with light_console(runs_dir=labels_dir / "x", labels_dir=labels_dir / "frames") as c:  # --labels-dir
        assert httpx.get(c.url + "/api/v1/label/folders", headers=auth(VIEWER)).json()[0]["name"] == "rec1"


@pytest.mark.slow  # a browser, like the other Chromium tests
def test_click_absent_undo_and_save(labels_dir):
    from playwright.sync_api import expect

    assert Path(CHROMIUM).exists()
    folder = labels_dir / "frames" / "rec1"
    with light_console(runs_dir=labels_dir) as c, console_page(c.url, OP1, {"width": 1280, "height": 860}) as (page, errors):
        page.goto(c.url + "/static/index.html")
        page.goto(c.url + "/static/label.html")
        expect(page.get_by_test_id("progress")).to_have_text("0 of 4 labelled · 0 absent")
        expect(page.get_by_test_id("position")).to_have_text("image 1 / 4: t000000.000000.jpg")
        img = page.get_by_test_id("frame")
        page.wait_for_function("() => document.getElementById('frame').naturalWidth > 0")
        box = img.bounding_box()
        assert box["width"] < W - 200  # shown scaled down
        cx, cy = round(box["x"] + 0.4 * box["width"]), round(box["y"] + 0.6 * box["height"])  # whole CSS px
        ox, oy = cx - box["x"], cy - box["y"]
        page.mouse.click(cx, cy)
        expect(page.get_by_test_id("progress")).to_have_text("1 of 4 labelled · 0 absent")
        expect(page.get_by_test_id("position")).to_have_text("image 2 / 4: t000001.000000.jpg")  # advanced
        page.keyboard.press("a")
        expect(page.get_by_test_id("progress")).to_have_text("2 of 4 labelled · 1 absent")
        page.keyboard.press("a")  # image 3 absent too ...
        expect(page.get_by_test_id("progress")).to_have_text("3 of 4 labelled · 2 absent")
        page.keyboard.press("u")  # ... undone: back on image 3, not labelled
        expect(page.get_by_test_id("progress")).to_have_text("2 of 4 labelled · 1 absent")
        expect(page.get_by_test_id("state")).to_have_text("not labelled")
        page.keyboard.press("ArrowLeft")
        page.keyboard.press("ArrowLeft")  # image 1: its tip marker where it was clicked
        expect(page.get_by_test_id("marker")).to_be_visible()
        m = page.get_by_test_id("marker").bounding_box()
        assert abs(m["x"] + m["width"] / 2 - cx) < 1.0 and abs(m["y"] + m["height"] / 2 - cy) < 1.0
        labels = load_labels(folder)
        assert set(labels) == {"t000000.000000.jpg", "t000001.000000.jpg"}
        assert labels["t000001.000000.jpg"] == Label(W, H, None)
        x, y = labels["t000000.000000.jpg"].tip
        assert abs(x - ox * W / box["width"]) <= 1.0 and abs(y - oy * H / box["height"]) <= 1.0
        doc = json.loads((folder / LABELS_FILE).read_text())
        assert [a["keypoints"][2] for a in doc["annotations"]] == [2] and len(doc["images"]) == 2
        assert errors == [], errors
