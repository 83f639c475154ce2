"""RoiTracker: window geometry and exact pixel mapping, fallback rules, accuracy vs the full frame on
held-out rendered frames (seed 3100), and a moving-tip sequence that leaves the image."""

import os

import cv2
import numpy as np
import pytest
import torch

from controller.kinematics import camera, dq
from controller.tracker import heatmaps, load_tracker
from controller.tracker.dataset import sample_poses, uv_to_net
from controller.tracker.infer import DEFAULT_WEIGHTS
from controller.tracker.render import ABSENT, VISIBLE, Style, TextureBank, render_scene, tip_status
from controller.tracker.roi import RoiTracker
from controller.tracker.roi_eval import compare

pytestmark = pytest.mark.skipif(not os.path.exists(DEFAULT_WEIGHTS), reason="no shipped weights")


@pytest.fixture(scope="module")
def tracker():
    return load_tracker(threads=1)


@pytest.fixture(scope="module")
def roi(tracker):
    return RoiTracker(tracker, window=192)


def test_window_must_be_a_multiple_of_32(tracker):
    with pytest.raises(ValueError):
        RoiTracker(tracker, window=200)
    assert load_tracker(roi=True).window == 192


def test_window_rect_is_clamped_and_snapped_to_whole_source_pixels(roi):
    for centre in [(300.0, 250.0), (3.0, 2.0), (570.0, 575.0), (101.3, 413.9)]:
        x0, y0, c0, r0, c1, r1 = roi.window_rect(centre, (1080, 1920, 3))
        assert 0 <= x0 <= 576 - 192 and 0 <= y0 <= 576 - 192
        assert x0 % 3 == 0 and y0 % 8 == 0  # x0·1920/576, y0·1080/576 whole
        assert (c1 - c0, r1 - r0) == (640, 360)  # 192 576-px = 640 × 360 frame px
        assert (c0, r0) == (x0 * 10 // 3, y0 * 15 // 8)
        if 96 <= centre[0] <= 480:
            assert abs(x0 + 95.5 - centre[0]) <= 1.5  # centred to the snap step (3 576-px)
    assert roi.window_rect((3.0, 2.0), (1080, 1920, 3))[:2] == (0, 0)
    assert roi.window_rect((570.0, 575.0), (1080, 1920, 3))[:2] == (384, 384)


def test_window_pixels_equal_the_full_resize(roi):
    frame = np.random.default_rng(0).integers(0, 256, (1080, 1920, 3), dtype=np.uint8)
    full = cv2.resize(frame, (576, 576), interpolation=cv2.INTER_AREA)
    x0, y0, c0, r0, c1, r1 = roi.window_rect((250.0, 300.0), frame.shape)
    win = cv2.resize(frame[r0:r1, c0:c1], (192, 192), interpolation=cv2.INTER_AREA)
    assert np.array_equal(win, full[y0:y0 + 192, x0:x0 + 192])


@pytest.mark.parametrize("shape", [(1080, 1920, 3), (540, 960, 3)])
def test_window_peak_maps_to_the_full_frame_pixel(tracker, shape):
    """A heatmap peak at window cell (gx, gy) comes back at the full-res pixel of 576-px x0 + x_w."""
    roi = RoiTracker(tracker, window=192)
    gx, gy = 17.3, 30.6  # cells of the 48×48 window heatmap
    z = torch.tensor(heatmaps.log_gaussian_map(48, 48, (gx, gy), peak=12.0), dtype=torch.float32)[None, None]
    roi.scripted = lambda x: z
    frame = np.zeros(shape, np.uint8)
    r, edge = roi.predict_window(frame, (300.0, 200.0))
    x0, y0 = roi.window_rect((300.0, 200.0), shape)[:2]
    dx, dy, _ = heatmaps.decode(z.numpy()[0, 0])  # ≈ (gx, gy): soft-argmax over a 7×7 patch
    assert abs(dx - gx) < 0.05 and abs(dy - gy) < 0.05
    x576, y576 = x0 + heatmaps.grid_to_input(dx, 4), y0 + heatmaps.grid_to_input(dy, 4)
    K = tracker.K
    u = (x576 + 0.5) * K.width / 576 - 0.5 - K.cx  # README: x_576 = (col + ½)·576/1920 − ½
    v = (y576 + 0.5) * K.height / 576 - 0.5 - K.cy
    assert abs(r.u - u) < 1e-3 and abs(r.v - v) < 1e-3  # full-res px
    assert r.visible and not edge
    roi.scripted = lambda x: torch.tensor(heatmaps.log_gaussian_map(48, 48, (2.0, 20.0), peak=12.0),
                                          dtype=torch.float32)[None, None]
    assert roi.predict_window(frame, (300.0, 200.0))[1]  # x_w = 9.5 < 24 and x0 > 0: interior edge


def test_refresh_and_fallback_rules(tracker):
    bank = TextureBank.get(3100 + 7919, 4)
    rng = np.random.default_rng([3100, 7])
    x_cam, x_tip = sample_poses(rng)
    frame, uv = render_scene(x_cam, x_tip, Style.random(rng, 4), bank, rng=rng)
    roi = RoiTracker(tracker, window=192, refresh=4)
    modes = []
    for _ in range(7):
        r = roi.predict(frame)
        modes.append(roi.mode)
        assert r.visible and np.hypot(r.u - uv[0], r.v - uv[1]) < 15  # full-res px
    assert modes == ["full", "roi", "roi", "roi", "full", "roi", "roi"]
    blank = np.full((1080, 1920, 3), 128, np.uint8)
    assert not roi.predict(blank).visible and roi.mode == "roi+full"  # window miss -> full, same frame
    roi.predict(blank)
    assert roi.mode == "full"  # nothing tracked: full frames
    assert roi.counts == {"full": 3, "roi": 5, "roi+full": 1}


ACC_MARGIN = {"detection": 0.03, "p95_px": 3.0, "false": 0.03}


@pytest.fixture(scope="module")
def acc(tracker):
    return compare(frames=60, negatives=40, seed=3100, windows=(192,), offset=40.0, tracker=tracker)


@pytest.mark.slow  # 100 rendered frames: ≈ 15–30 s here
def test_roi_accuracy_within_margins_of_the_full_frame(acc):
    full, win, pol = acc["full"], acc["192"]["window"], acc["192"]["policy"]
    assert acc["n_visible"] == 60 and acc["n_absent"] == 40
    assert full["detection_rate"] >= 0.9 and full["p95_px"] < 15
    for s in (win, pol):
        assert s["detection_rate"] >= full["detection_rate"] - ACC_MARGIN["detection"]
        assert s["p95_px"] <= full["p95_px"] + ACC_MARGIN["p95_px"]
        assert s["median_px"] <= full["median_px"] + 1.0
        assert s["false_detection_rate"] <= full["false_detection_rate"] + ACC_MARGIN["false"]
    assert acc["192"]["edge_rate_visible"] <= 0.05  # a ±40 offset rarely puts the tip within 24 px of an edge


def _moving_sequence(n: int, du_px: float, seed: int = 3100):
    """Fixed camera, drill translated along the camera's image-x axis: ``du_px`` full-res px per frame."""
    for x_cam, xt, style, bank, rng in _moving_poses(n, du_px, seed):
        frame, uv = render_scene(x_cam, xt, style, bank, rng=rng)
        yield frame, uv, tip_status(x_cam, xt)[0]


def _moving_poses(n: int, du_px: float, seed: int = 3100):
    rng = np.random.default_rng([seed, 99])
    bank = TextureBank.get(seed + 7919, 4)
    while True:
        x_cam, x_tip = sample_poses(rng)
        uv0 = camera.project(x_cam, dq.translation(x_tip)[1:])
        if abs(uv0[0] + 300) < 250 and abs(uv0[1]) < 300:  # start left of centre, away from the rows' ends
            break
    style = Style.random(rng, 4)
    R = dq.rotation_matrix(dq.rotation(x_cam))
    r_tip, t0 = dq.rotation(x_tip), dq.translation(x_tip)[1:]
    step = R[:, 0] * 1e-4
    uv1 = camera.project(x_cam, t0 + step)
    step = step * du_px / (uv1[0] - uv0[0])
    for i in range(n):
        yield x_cam, dq.from_rt(r_tip, t0 + i * step), style, bank, rng


def test_sequence_follows_the_tip_and_falls_back_when_it_leaves(tracker):
    roi = RoiTracker(tracker, window=192, refresh=16)
    rows = []
    for frame, uv, status in _moving_sequence(24, 80.0):  # 80 full-res px = 24 576-px per frame
        r = roi.predict(frame)
        rows.append((status, roi.mode, r, uv))
    vis = [(m, r, uv) for s, m, r, uv in rows if s == VISIBLE]
    gone = [(m, r) for s, m, r, _ in rows if s == ABSENT]
    assert len(vis) >= 10 and len(gone) >= 3
    errs = [np.hypot(r.u - uv[0], r.v - uv[1]) for _, r, uv in vis]
    assert np.median(errs) < 6 and max(errs) < 20  # full-res px
    assert all(r.visible for _, r, _ in vis)
    assert sum(m == "roi" for m, _, _ in vis) >= len(vis) - 2  # tracked in the window
    assert all(not r.visible for _, r in gone)
    assert [m for m, _ in gone][1:] == ["full"] * (len(gone) - 1)  # after the first miss: full frames
    assert gone[0][0] in ("roi+full", "full")
    net_x = [uv_to_net(uv)[0] for _, _, uv in vis]
    assert net_x[-1] - net_x[0] > 200  # it really moved [576-px]


def test_predict_from_renders_only_what_the_window_reads(tracker):
    """``predict_from`` with a renderer behind ``read``, as ``fovcam experiment --tracker unet`` runs it:
    tracked frames render only the window's source rectangle, and the tip is found as on whole frames."""
    K = camera.DEFAULT_INTRINSICS
    roi, lazy = RoiTracker(tracker), RoiTracker(tracker)
    reads, errs, errs_whole = [], [], []
    for x_cam, xt, style, bank, rng in _moving_poses(12, 40.0):
        uv = camera.project(x_cam, dq.translation(xt)[1:])  # full-res centre-adjusted px

        def read(rect, x_cam=x_cam, xt=xt, style=style, bank=bank, rng=rng):
            reads.append(rect)
            return render_scene(x_cam, xt, style, bank, K=K, rng=rng, window=rect)[0]

        r = lazy.predict_from((K.height, K.width, 3), read)
        w = roi.predict(render_scene(x_cam, xt, style, bank, K=K, rng=rng)[0])
        errs.append(np.hypot(r.u - uv[0], r.v - uv[1]) if r.visible else np.inf)
        errs_whole.append(np.hypot(w.u - uv[0], w.v - uv[1]) if w.visible else np.inf)
    assert reads[0] is None and lazy.counts["roi"] >= 10  # the first frame whole, then windows
    for rect in reads[1:]:
        if rect is not None:
            c0, r0, c1, r1 = rect
            assert (c1 - c0, r1 - r0) == (640, 360)  # 192² 576-px of a 1920×1080 frame: 1/9 of its pixels
    assert max(errs) < 20 and np.median(errs) < np.median(errs_whole) + 2.0  # full-res px
