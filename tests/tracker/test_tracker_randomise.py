"""Domain randomisation: occluders never cover the tip, motion blur keeps the apex, the sim's look is unchanged."""

import numpy as np

from controller.tracker.dataset import sample_poses
from controller.tracker.randomise import APEX_CLEAR_PX, Extras, after_drill, draw_distractors
from controller.tracker.render import Style, TextureBank, render_scene


def test_occluders_stay_clear_of_the_apex():
    frame = np.full((1080, 1920, 3), 128, np.uint8)
    apex = np.array([900.0, 500.0])
    ex = Extras(blobs=[("blood", np.array([0.47, 0.46]), 200.0, 0.95), ("smoke", np.array([0.2, 0.2]), 100.0, 0.9)])
    out = after_drill(frame.copy(), ex, apex, np.random.default_rng(0))
    yy, xx = np.mgrid[0:1080, 0:1920]
    near = np.hypot(xx - apex[0], yy - apex[1]) < APEX_CLEAR_PX
    assert np.array_equal(out[near], frame[near])  # the first blob (over the tip) is dropped or masked
    assert (out != frame).any()  # the second one is drawn


def test_motion_blur_and_colour_fringes_keep_a_centred_dot_centred():
    frame = np.zeros((1080, 1920, 3), np.uint8)
    frame[540, 960] = 255
    ex = Extras(motion_px=9.0, motion_angle=0.6, chroma=0.002)
    out = after_drill(frame, ex, None, np.random.default_rng(0)).astype(float)
    g = out[..., 1]
    yy, xx = np.mgrid[0:1080, 0:1920]
    assert g.sum() > 0
    assert abs((g * xx).sum() / g.sum() - 960) < 0.6 and abs((g * yy).sum() / g.sum() - 540) < 0.6


def test_distractors_draw_and_plain_style_renders_as_before():
    bg = np.full((540, 960, 3), 100, np.uint8)
    ex = Extras(wires=[(np.array([[0.0, 0.5], [1.0, 0.5]]), 6.0, (20.0, 20.0, 20.0))],
                bars=[(np.array([0.5, -1.0]), np.array([0.5, 2.0]), 40.0, 200.0, 0.0)])
    draw_distractors(bg, ex, np.random.default_rng(0))
    assert (bg[268:272, 100:400] < 60).all()  # the wire (6 px at 1920 wide -> 3 px here)
    assert bg[100, 480].mean() > 150 and bg[100, 100].mean() == 100  # the bar (radius 20 px here), not beside it
    bank = TextureBank.get(5, 2, 256)
    rng = np.random.default_rng(1)
    x_cam, x_tip = sample_poses(rng)
    style = Style.random(np.random.default_rng(2), 2)
    assert style.extras is None and style.tip_power == 1.0
    a, uv_a = render_scene(x_cam, x_tip, style, bank, rng=np.random.default_rng(4))
    b, uv_b = render_scene(x_cam, x_tip, style, bank, rng=np.random.default_rng(4))
    assert np.array_equal(a, b) and uv_a == uv_b
