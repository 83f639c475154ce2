"""The second look (controller/tracker/refine.py, refine_train.py): crop geometry, the pixel mapping at
full and half frame size, the flips' tip, targets, the shipped photo weights' refiner on held-out
photo frames, and ``fovcam tracker refine`` end to end on a few frames."""

import json

import cv2
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from controller.cli import main as fovcam
from controller.control.measurement import TipSample
from controller.kinematics.camera import DEFAULT_INTRINSICS
from controller.sim.camera import scaled_intrinsics
from controller.tracker import heatmaps
from controller.tracker.dataset import make_bank, sample_frame
from controller.tracker.infer import DEFAULT_WEIGHTS, PHOTO_WEIGHTS, TipTracker
from controller.tracker.refine import (
    CROP,
    TipRefiner,
    camera_crop,
    crop_origin,
    frame_pixel,
    frame_reader,
    read_crop,
)
from controller.tracker.refine_train import dihedral, targets, train_refiner
from controller.tracker.render import VISIBLE
from controller.tracker.roi import RoiTracker

K = DEFAULT_INTRINSICS


def test_read_crop_pads_outside_the_frame_with_zeros():
    frame = np.random.default_rng(0).integers(1, 255, (60, 90, 3), dtype=np.uint8)
    inner = read_crop(frame_reader(frame), frame.shape, 10, 5, 20)
    assert np.array_equal(inner, frame[5:25, 10:30])
    corner = read_crop(frame_reader(frame), frame.shape, -7, -3, 20)
    assert np.array_equal(corner[3:, 7:], frame[:17, :13]) and not corner[:3].any() and not corner[:, :7].any()
    assert not read_crop(frame_reader(frame), frame.shape, 200, 5, 20).any()  # wholly outside
    assert crop_origin(100.4, 50.6, 160) == (20, -29)


def test_camera_crop_covers_the_same_share_of_the_frame_at_any_size():
    """The crop's side is CROP px of a 1920-wide frame whatever the intrinsics: 80 px of a 960×540 frame
    resized to CROP, so the half-size crop is the full-size crop at half resolution."""
    full = np.random.default_rng(1).integers(0, 255, (1080, 1920, 3), dtype=np.uint8)
    half = cv2.resize(full, (960, 540), interpolation=cv2.INTER_AREA)
    img_f, x0_f, y0_f, s_f = camera_crop(frame_reader(full), full.shape, 800.0, 400.0)
    img_h, x0_h, y0_h, s_h = camera_crop(frame_reader(half), half.shape, 400.0, 200.0)
    assert (s_f, s_h) == (1.0, 0.5) and img_f.shape == img_h.shape == (CROP, CROP, 3)
    assert (x0_f, y0_f, x0_h, y0_h) == (720, 320, 360, 160)
    assert np.array_equal(img_h, cv2.resize(half[160:240, 360:440], (CROP, CROP), interpolation=cv2.INTER_LINEAR))
    assert np.abs(cv2.resize(img_f, (80, 80), interpolation=cv2.INTER_AREA).astype(int)
                  - half[160:240, 360:440].astype(int)).max() <= 1  # the same part of the scene


class _Brightest(torch.nn.Module):
    """A stand-in network: logits = 4×4-pooled brightness, sharp, so the decoded peak is the bright dot."""

    def forward(self, x):
        return 50.0 * F.avg_pool2d(x.mean(1, keepdim=True), 4)


@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_refine_maps_the_crop_peak_back_to_camera_pixels(scale):
    """A 4×4 bright square at a known frame pixel, the first guess 30 px off: the refined (u, v) is the
    square's centre in K's pixels, at full size and on a half-size frame (the vision child's)."""
    Kf = scaled_intrinsics(K, scale)
    ref = TipRefiner(_Brightest(), CROP, 4, 127.5, 64.0)
    for col, row in ((700.0, 400.0), (5.0, 1070.0), (1500.0, 12.0)):  # K px (square centre), two by the border
        c_f, r_f = (col + 0.5) * scale - 0.5, (row + 0.5) * scale - 0.5
        frame = np.zeros((Kf.height, Kf.width, 3), np.uint8)
        h = int(round(2 * scale))
        i0, j0 = int(round(r_f + 0.5 - h)), int(round(c_f + 0.5 - h))
        frame[max(i0, 0):i0 + 2 * h, max(j0, 0):j0 + 2 * h] = 255
        centre_f = ((max(j0, 0) + j0 + 2 * h - 1) / 2, (max(i0, 0) + i0 + 2 * h - 1) / 2)  # frame px
        want = ((centre_f[0] + 0.5) / scale - 0.5 - K.cx, (centre_f[1] + 0.5) / scale - 0.5 - K.cy)
        first = TipSample(col - K.cx + 30.0, row - K.cy - 20.0, 0.9, True)
        u, v = ref.refine(first, frame.shape, frame_reader(frame), K)
        assert abs(u - want[0]) <= 1.0 / scale and abs(v - want[1]) <= 1.0 / scale, (col, row, u, v, want)
        c, r = ref.at(frame_reader(frame), frame.shape, *frame_pixel(first, frame.shape, K))  # in frame px
        assert np.allclose(((c + 0.5) / scale - 0.5 - K.cx, (r + 0.5) / scale - 0.5 - K.cy), (u, v), atol=1e-9)


def test_dihedral_moves_the_tip_with_the_image():
    img = np.zeros((CROP, CROP, 3), np.uint8)
    tip = (37.0, 120.0)
    img[120, 37] = 255
    for turns in range(4):
        for flip in (False, True):
            out, (x, y) = dihedral(img, tip, turns, flip)
            assert out[int(y), int(x), 0] == 255 and out.sum() == 3 * 255


def test_targets_gaussian_inside_null_near_the_border_or_without_a_tip():
    t = targets(np.array([[81.5, 40.5], [1.0, 80.0], [np.nan, np.nan]], np.float32), CROP, 4)
    g = CROP // 4
    assert t.shape == (3, g * g + 1) and np.allclose(t.sum(1), 1.0)
    iy, ix = divmod(int(np.argmax(t[0, :-1])), g)
    assert (ix, iy) == (round(heatmaps.input_to_grid(81.5, 4)), round(heatmaps.input_to_grid(40.5, 4)))
    assert t[1, -1] == 1.0 and t[2, -1] == 1.0


@pytest.fixture(scope="module")
def photo_tracker():
    return TipTracker(PHOTO_WEIGHTS, threads=1)


def test_shipped_photo_weights_refine_held_out_photo_frames(photo_tracker):
    """Held-out photo groups (never trained on), data seed 6100: the refined pixels' median error is
    well under the first network's and no frame within 20 px before is lost by the refiner."""
    trk = photo_tracker
    assert trk.refiner is not None
    bank = make_bank(6100, "photos", "held_out")
    before, after = [], []
    i = 0
    while len(before) < 24:
        frame, uv, status = sample_frame(np.random.default_rng([6100, i]), bank, "visible", with_status=True)
        i += 1
        if status != VISIBLE:
            continue
        first = trk.decode(trk.heatmap(trk.preprocess(frame))[0])
        res = trk.predict(frame)
        assert (res.confidence, res.visible) == (first.confidence, first.visible)  # the first network's
        before.append(np.hypot(first.u - uv[0], first.v - uv[1]))
        after.append(np.hypot(res.u - uv[0], res.v - uv[1]))
    before, after = np.array(before), np.array(after)
    assert np.median(after) < 0.75 * np.median(before), (np.median(before), np.median(after))
    assert not ((before <= 20) & (after > 20)).any()


def test_roi_window_results_go_through_the_refiner(photo_tracker):
    """RoiTracker: the kept window result is the refined one (the full-frame path refines in predict)."""
    bank = make_bank(6100, "photos", "held_out")
    i = 0
    while not photo_tracker.predict(frame := sample_frame(np.random.default_rng([6100, i]), bank, "visible")[0]).visible:
        i += 1
    calls, real = [], photo_tracker.refined
    photo_tracker.refined = lambda first, shape, read: calls.append(first) or real(first, shape, read)
    try:
        roi = RoiTracker(photo_tracker)
        results = [roi.predict(frame) for _ in range(3)]
    finally:
        photo_tracker.refined = real
    assert len(calls) == 3 and roi.counts == {"full": 1, "roi": 2, "roi+full": 0}
    want = real(calls[1], frame.shape, frame_reader(frame))  # the second frame: the window's result, refined
    assert (results[1].u, results[1].v) == (want.u, want.v) != (calls[1].u, calls[1].v)


def test_refine_cli_rejects_bad_arguments(tmp_path, capsys):
    assert fovcam(["tracker", "refine", "--weights", str(tmp_path / "no.pt"), "--out", str(tmp_path / "x.pt")]) == 2
    assert "--weights" in capsys.readouterr().err
    assert fovcam(["tracker", "refine", "--weights", PHOTO_WEIGHTS, "--out", str(tmp_path / "x.pth")]) == 2
    assert "--out must be a .pt" in capsys.readouterr().err
    assert fovcam(["tracker", "refine", "--weights", PHOTO_WEIGHTS, "--out", str(tmp_path / "x.pt"),
                   "--images", "3"]) == 2
    assert "--images must be >= 20, got 3" in capsys.readouterr().err


def test_train_refiner_end_to_end_small(tmp_path):
    """``train_refiner`` (what ``fovcam tracker refine`` runs) on 24 frames over a 4-texture bank, one epoch:
    the weights load with a refiner, the first network and its threshold unchanged, and the card has the
    refiner's section."""
    out = tmp_path / "w.pt"
    train_refiner(DEFAULT_WEIGHTS, str(out), images=24, seed=3, epochs=1, workers=1, backgrounds="procedural",
                  n_textures=4, log=lambda m: None)
    ck, ck0 = torch.load(out, weights_only=True), torch.load(DEFAULT_WEIGHTS, weights_only=True)
    assert ck["threshold"] == ck0["threshold"] and torch.equal(ck["state_dict"]["head.weight"],
                                                               ck0["state_dict"]["head.weight"])
    assert ck["refiner"]["crop"] == CROP and TipTracker(str(out), script=False).refiner is not None
    card = json.loads((tmp_path / "w.json").read_text())["refiner"]
    assert card["data"]["frames"] == 24 and card["data"]["backgrounds"] == "procedural"
    assert card["validation"]["n_visible_frames"] >= 1 and card["steps"] == 1


def test_save_weights_carries_a_refiner(tmp_path):
    """What ``fovcam tracker finetune`` does with start weights that carry a refiner: the entry is written
    back unchanged beside the fine-tuned first network."""
    from controller.tracker import models
    from controller.tracker.train import save_weights

    entry = torch.load(PHOTO_WEIGHTS, weights_only=True)["refiner"]
    out = tmp_path / "ft.pt"
    save_weights(str(out), models.build("lite"), "lite", 0.8, None, {}, refiner=entry)
    ck = torch.load(out, weights_only=True)
    assert ck["refiner"]["crop"] == entry["crop"] and all(
        torch.equal(ck["refiner"]["state_dict"][k], v) for k, v in entry["state_dict"].items())
    assert TipTracker(str(out), script=False).refiner is not None
    save_weights(str(out), models.build("lite"), "lite", 0.8, None, {})
    assert "refiner" not in torch.load(out, weights_only=True)
