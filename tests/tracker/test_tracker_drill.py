"""The drill sprite's shading restricted to the rows each term changes and to the box the bit covers, and
the renderer's background thread: the same pixels as the plain formulations they replace."""

from concurrent.futures import Future

import numpy as np

from controller.tracker import render
from controller.tracker.dataset import sample_poses
from controller.tracker.drill import drill_sprite, sprite_geometry
from controller.tracker.render import Style, TextureBank, render_scene


def _whole_sprite_reference(style, a, g, ddepth, depth_tip, s0, s1, margin, step, phase):
    """Every shading term over the whole sprite, selected with np.where (the renderer's first form)."""
    t, taper, x, alpha, half = sprite_geometry(style, a, g, ddepth, depth_tip, s0, s1, margin, step)
    nz = np.sqrt(1 - x * x)
    if style.bit_len_m > float(t[0]):
        inten = 0.25 + 0.55 * nz + 0.2 * x * np.sign(style.spec_pos)
        inten = inten + style.spec_gain * np.exp(-(((x - style.spec_pos) / style.spec_width) ** 2))
        flute = 0.5 + 0.5 * np.cos(2 * (np.arcsin(x) - 2 * np.pi * t[:, None] / style.flute_pitch_m) + phase)
        on_bit = ((t > 0.4 * style.cone_len_m) & (t < style.bit_len_m))[:, None]
        inten = inten * np.where(on_bit, 1 - style.flute_depth * flute ** 3, 1.0)
        inten = np.where((t < style.cone_len_m)[:, None], inten * 0.85 + 0.1 * (1 - np.abs(x)), inten)
    else:
        inten = np.zeros_like(x)
    inten = np.where((taper > 0)[:, None], 0.35 + 0.45 * nz + 0.3 * np.exp(-(((x + 0.3) / 0.3) ** 2)), inten)
    col = inten[..., None] * np.asarray(style.metal, np.float32)
    return np.concatenate([col * alpha[..., None], alpha[..., None] * 255.0], axis=2).astype(np.float32), half


def test_sprite_equals_whole_sprite_shading_bit_for_bit():
    rng = np.random.default_rng(0)
    for k in range(60):
        style = (Style.random_rich if k % 2 else Style.random)(rng, 4)
        a, g, ddepth = rng.uniform(5e4, 4e5), rng.uniform(1e5, 5e5), rng.uniform(-0.5, 0.5)
        bit = style.bit_len_m * a
        # the fine sprite (apex to the bit's end, cone and flutes) and the coarse one (bit end, chuck)
        # (and, every tenth style, an empty span: no row is covered)
        spans = [(0.0, min(bit, rng.uniform(100, 3000)), 1.0), (bit, bit + rng.uniform(10, 3000), 4.0)]
        for s0, s1, step in spans + ([(bit, bit - 2.0, 1.0)] if k % 10 == 0 else []):
            args = (style, a, g, ddepth, 0.405, s0, s1, int(rng.integers(3, 30)), step, rng.uniform(0, 6))
            pre, half = drill_sprite(*args)
            ref, half_ref = _whole_sprite_reference(*args)
            assert half == half_ref and pre.dtype == ref.dtype == np.float32
            np.testing.assert_array_equal(pre, ref)


class _Inline:
    """An executor that runs the job at once, in the caller's thread."""

    def submit(self, fn, *args):
        f = Future()
        f.set_result(fn(*args))
        return f


def test_background_thread_gives_the_serial_pixels(monkeypatch):
    bank = TextureBank.get(123, 2, 512)
    rng = np.random.default_rng(3)
    scenes = [(*sample_poses(rng, kind), Style.random(rng, 2)) for kind in ("visible", "visible", "edge", "outside")]
    scenes[1][2].shadow = (40.0, -60.0)
    threaded = [render_scene(x_cam, x_tip, st, bank, rng=np.random.default_rng(i))
                for i, (x_cam, x_tip, st) in enumerate(scenes)]
    monkeypatch.setattr(render, "_background_pool", lambda: _Inline())
    for i, (x_cam, x_tip, st) in enumerate(scenes):
        frame, uv = render_scene(x_cam, x_tip, st, bank, rng=np.random.default_rng(i))
        np.testing.assert_array_equal(frame, threaded[i][0])
        assert uv == threaded[i][1]
