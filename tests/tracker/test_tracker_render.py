"""Renderer: ground truth equals camera.project, and the rendered apex sits on that pixel."""

import dataclasses

import numpy as np
import pytest

from controller.kinematics import camera, dq
from controller.tracker import render_frame
from controller.tracker.dataset import sample_poses
from controller.tracker.render import Style, TextureBank, render_scene


@pytest.fixture(scope="module")
def bank():
    return TextureBank.get(123, 2, 512)


def test_ground_truth_matches_camera_project(bank):
    rng = np.random.default_rng(0)
    for i in range(12):
        kind = ["visible", "visible", "outside"][i % 3]
        x_cam, x_tip = sample_poses(rng, kind)
        frame, uv = render_scene(x_cam, x_tip, Style.random(rng, 2), bank, rng=rng)
        assert frame.shape == (1080, 1920, 3) and frame.dtype == np.uint8
        ref = camera.project(x_cam, dq.translation(x_tip)[1:])
        if kind == "visible":
            assert uv is not None and np.allclose(uv, ref, atol=1e-9)
            assert camera.in_image(uv)
        else:
            assert uv is None and not camera.in_image(ref)


def test_camera_distance_and_no_tip_behind(bank):
    rng = np.random.default_rng(1)
    for _ in range(20):
        x_cam, x_tip = sample_poses(rng)
        d = np.linalg.norm(dq.translation(x_cam)[1:] - dq.translation(x_tip)[1:])
        assert 0.395 - 1e-9 <= d <= 0.415 + 1e-9
    x_cam, x_tip = sample_poses(rng)
    flipped = dq.from_rt(dq.qmul(dq.rotation(x_cam), [0, 1.0, 0, 0]), dq.translation(x_cam))  # looks away
    assert render_frame(flipped, x_tip, rng=rng)[1] is None


def _clean_style(rng):
    s = Style.random(rng, 2)
    return dataclasses.replace(s, noise=0.0, jpeg_quality=None, shadow=None, dof_px_per_mm=0.05)


def test_drill_apex_is_at_ground_truth_pixel(bank):
    rng = np.random.default_rng(7)
    for _ in range(6):
        x_cam, x_tip = sample_poses(rng)
        style = _clean_style(rng)
        with_drill, uv = render_scene(x_cam, x_tip, style, bank, rng=np.random.default_rng(1))
        without, _ = render_scene(x_cam, x_tip, style, bank, rng=np.random.default_rng(1), draw_drill=False)
        mask = np.abs(with_drill.astype(int) - without.astype(int)).max(2) > 25
        rows, cols = np.nonzero(mask)
        assert len(rows) > 500  # the bit is there
        p0 = np.array(camera.to_image(*uv))
        far = np.array(camera.to_image(*camera.project(x_cam, dq.translation(x_tip)[1:]
                                                       - 1e-3 * dq.rotation_matrix(dq.rotation(x_tip))[:, 2])))
        e = (far - p0) / np.linalg.norm(far - p0)
        s = (np.stack([cols, rows], 1) - p0) @ e
        assert s.min() > -3.0  # nothing of the drill lies beyond the apex
        nearest = np.min(np.hypot(cols - p0[0], rows - p0[1]))
        assert nearest < 3.0  # drill pixels reach the apex pixel
        # the shaft widens away from the apex: few pixels within 5 px, many within 60 px
        d = np.hypot(cols - p0[0], rows - p0[1])
        assert (d < 5).sum() < (d < 60).sum() / 10


def test_appearance_varies_with_seed():
    a = TextureBank(1, 1, 256).textures[0].astype(float)
    b = TextureBank(2, 1, 256).textures[0].astype(float)
    assert np.abs(a - b).mean() > 5
    assert a.std() > 3  # textured, not flat


def _pose_with_apex_at(rng, u, v):
    """A random pose, then the camera shifted so that the apex projects to (u, v) exactly (re-aims)."""
    x_cam, x_tip = sample_poses(rng)
    R = dq.rotation_matrix(dq.rotation(x_cam))
    tip = dq.translation(x_tip)[1:]
    K = camera.DEFAULT_INTRINSICS
    ray = R @ np.array([u / K.fx, v / K.fy, -1.0])
    c = tip - 0.405 * ray / np.linalg.norm(ray)
    return dq.from_rt(dq.rotation(x_cam), c), x_tip


def test_tip_status_definition_agrees_with_camera_projection():
    from controller.tracker.render import ABSENT, ABSENT_MARGIN_PX, PARTIAL, TIP_BACK_M, VISIBLE, tip_status

    rng = np.random.default_rng(11)
    K = camera.DEFAULT_INTRINSICS
    seen = set()
    for i in range(300):
        # apex anywhere from well inside to well outside the image
        u = rng.uniform(-K.width / 2 - 60, K.width / 2 + 60)
        v = rng.uniform(-K.height / 2 - 60, K.height / 2 + 60)
        x_cam, x_tip = _pose_with_apex_at(rng, u, v)
        st, uv = tip_status(x_cam, x_tip)
        tip = dq.translation(x_tip)[1:]
        kdir = dq.rotation_matrix(dq.rotation(x_tip))[:, 2]
        apex = camera.project(x_cam, tip)
        back = camera.project(x_cam, tip - TIP_BACK_M * kdir)
        assert np.allclose(apex, (u, v), atol=1e-6)
        col, row = camera.to_image(*apex)
        out = np.hypot(max(-col, 0, col - (K.width - 1)), max(-row, 0, row - (K.height - 1)))
        if camera.in_image(apex) and camera.in_image(back):
            assert st == VISIBLE and np.allclose(uv, apex)
        elif out > ABSENT_MARGIN_PX:
            assert st == ABSENT and uv is None
        else:
            assert st == PARTIAL
        seen.add(st)
        # render_scene agrees: uv is the apex when it is in the image, status identical
        if i < 6:
            frame, uv_r, st_r = render_scene(x_cam, x_tip, Style.random(rng, 2), TextureBank.get(123, 2, 512),
                                             rng=rng, return_status=True)
            assert st_r == st
            assert (uv_r is None) == (not camera.in_image(apex))
    assert seen == {VISIBLE, PARTIAL, ABSENT}


def test_hard_negative_kinds_have_the_shaft_in_view_and_no_tip():
    from controller.tracker.dataset import SHAFT_CHECK_M, _segment_hits_image, kind_for
    from controller.tracker.render import ABSENT, tip_status

    rng = np.random.default_rng(5)
    for kind in ("edge", "shaft"):
        for _ in range(30):
            x_cam, x_tip = sample_poses(rng, kind)
            assert tip_status(x_cam, x_tip)[0] == ABSENT
            tip = dq.translation(x_tip)[1:]
            kdir = dq.rotation_matrix(dq.rotation(x_tip))[:, 2]
            p0, p1 = camera.project(x_cam, tip), camera.project(x_cam, tip - SHAFT_CHECK_M * kdir)
            assert _segment_hits_image(p0, p1, camera.DEFAULT_INTRINSICS)
    kinds = [kind_for(i, 0.4) for i in range(2000)]
    assert abs(kinds.count("visible") / 2000 - 0.6) < 0.02
    assert all(k != "visible" for k in (kind_for(i, 1.0) for i in range(200)))
    assert kinds.count("edge") > kinds.count("outside")  # hard negatives dominate


def test_texture_bank_has_32_diverse_textures():
    from controller.tracker.dataset import N_TEXTURES

    assert N_TEXTURES >= 32
    bank = TextureBank(3, 12, 128)
    means = np.array([t.reshape(-1, 3).mean(0) for t in bank.textures])
    assert len(bank.textures) == 12
    assert np.ptp(means, axis=0).max() > 40  # colours differ across the bank


def test_texture_planes_compose_as_the_interleaved_image():
    """make_texture composes one colour plane at a time (textures._blend): bit for bit what the
    interleaved (n, n, 3) expressions give, with their float32 weights and float64 colours."""
    from controller.tracker.textures import _blend, make_texture

    rng = np.random.default_rng(0)
    img = rng.uniform(0, 255, (16, 16, 3))
    w = rng.random((16, 16), dtype=np.float32)
    pores, vessels = (1 - 0.6 * w, {"colour": np.array([40, 50, 90]) * 0.6, "w": w}), (1 - w, {"colour": np.array([50, 45, 150]), "w": w})
    glints = (1 - w, {"add": 250.0 * w})  # a float32 term, the same for every channel
    for keep, terms in (pores, vessels, glints):
        add = terms["add"][..., None] if "add" in terms else terms["colour"] * terms["w"][..., None]
        want = img * keep[..., None] + add
        planes = np.ascontiguousarray(np.moveaxis(img, -1, 0))
        _blend(planes, keep, **terms)
        assert np.array_equal(np.moveaxis(planes, 0, -1), want)
    tex = make_texture(np.random.default_rng(1), 64, "tissue")
    assert tex.shape == (64, 64, 3) and tex.dtype == np.uint8 and tex.flags.c_contiguous


@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_window_render_is_the_whole_frames_crop(bank, scale):
    """``render_scene(window=...)`` gives the whole frame's pixels there (noise and JPEG off: up to the
    background's blur grid and the blur at the window border) and the same centre-adjusted tip pixel."""
    from controller.sim.camera import scaled_intrinsics

    K = camera.DEFAULT_INTRINSICS if scale == 1.0 else scaled_intrinsics(camera.DEFAULT_INTRINSICS, scale)
    rng = np.random.default_rng(4)
    for _ in range(3):
        st = dataclasses.replace(Style.random(rng, 2), jpeg_quality=None, noise=0.0)
        x_cam, x_tip = sample_poses(rng)
        full, uv = render_scene(x_cam, x_tip, st, bank, K=K, rng=np.random.default_rng(1))
        col, row = int(uv[0] + K.cx), int(uv[1] + K.cy)
        c0, r0 = min(max(col - 160, 0), K.width - 320), min(max(row - 90, 0), K.height - 180)
        win, uv_w = render_scene(x_cam, x_tip, st, bank, K=K, rng=np.random.default_rng(1),
                                 window=(c0, r0, c0 + 320, r0 + 180))
        assert win.shape == (180, 320, 3)
        assert uv_w == pytest.approx(uv, abs=1e-9)
        d = np.abs(win.astype(int) - full[r0:r0 + 180, c0:c0 + 320].astype(int))
        assert d.mean() < 2.5 and d[12:-12, 12:-12].mean() < 2.0  # grey levels of 255
        assert np.percentile(d, 99) <= 16
    x_cam, x_tip = sample_poses(rng)
    with pytest.raises(ValueError, match="window must lie in the"):
        render_scene(x_cam, x_tip, st, bank, K=K, window=(0, 0, K.width + 1, 10))
    with pytest.raises(ValueError, match="without distortion"):
        render_scene(x_cam, x_tip, st, bank, K=camera.perturbed(K, 0.0, -0.2), window=(0, 0, 10, 10))
