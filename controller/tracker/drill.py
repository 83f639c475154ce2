"""The drill bit as sprites in bit coordinates, blurred along the bit and warped into the frame
(:func:`controller.tracker.render.render_scene`, step 2 of its pipeline).

A sprite's row runs along the projected bit axis from the apex, its column across it. The shading is
metallic with a specular streak, helical flutes, the cone at the tip and the chuck behind the bit; the
depth-of-field blur grows linearly from the apex to the sprite's far end; the affine warp puts the apex
exactly on the tip's pixel. ``style`` is a :class:`~controller.tracker.render.Style`.
"""

from __future__ import annotations

import cv2
import numpy as np

from controller.kinematics.camera import Intrinsics

__all__ = ["blur_rows", "composite", "drill_parts", "drill_sprite", "sprite_geometry"]


def drill_parts(style, p0: np.ndarray, e: np.ndarray, a: float, g: float, ddepth: float, depth_tip: float,
                K: Intrinsics, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    """The bit's blurred sprites and their affine maps ``[(pre, M)]`` for :func:`composite`.

    ``p0``: the apex [image px]; ``e``: the unit image direction from the apex up the bit; ``a``: image px
    per m along the bit; ``g``: px per m across it at the tip's depth ``depth_tip`` [m]; ``ddepth``: depth
    change per m up the bit. A fine sprite (1 image px per sprite px) for the bit, a coarse one (4 px) for
    what lies beyond it; both end 20 px past the image's farthest corner. Draws the flutes' phase from ``rng``.
    """
    n = np.array([-e[1], e[0]])
    corners = np.array([[0, 0], [K.width, 0], [0, K.height], [K.width, K.height]], float)
    s_max = min(max(float(((corners - p0) @ e).max()), 0.0) + 20.0, a * (style.bit_len_m + 0.02))
    d_tip = abs(depth_tip - style.focus_m) * 1e3
    d_far = abs(depth_tip + ddepth * s_max / a - style.focus_m) * 1e3
    sig0 = 0.5 + style.dof_px_per_mm * d_tip
    sig1 = 0.5 + style.dof_px_per_mm * d_far
    phase = float(rng.uniform(0, 2 * np.pi))
    s_cut = min(a * style.bit_len_m, s_max)
    spans = [(0.0, s_cut, 1.0)]  # (s0, s1, step): fine bit sprite, coarse chuck sprite
    if s_max > s_cut:
        spans.append((s_cut, s_max, 4.0))
    out = []
    for s0, s1, step in spans:
        sg0 = sig0 + (sig1 - sig0) * s0 / max(s_max, 1.0)
        sg1 = sig0 + (sig1 - sig0) * s1 / max(s_max, 1.0)
        margin = int(3 * max(sg0, sg1) / step) + 3
        pre, half = drill_sprite(style, a, g, ddepth, depth_tip, s0, s1, margin, step, phase)
        pre = blur_rows(pre, sg0 / step, sg1 / step)
        # sprite (col j, row i) -> image p0 + e (s0 + step (i − margin)) + n step (j − half)
        M = np.array([[n[0] * step, e[0] * step, p0[0] + e[0] * (s0 - step * margin) - n[0] * step * half],
                      [n[1] * step, e[1] * step, p0[1] + e[1] * (s0 - step * margin) - n[1] * step * half]])
        out.append((pre, M))
    return out


def sprite_geometry(style, a: float, g: float, ddepth: float, depth_tip: float, s0: float, s1: float,
                    margin: int, step: float):
    """The sprite's grid (arguments as in :func:`drill_sprite`): ``(t, taper, x, alpha, half)`` with ``t``
    (rows,) [m] along the axis, ``taper`` (rows,) 0 on the bit to 1 on the chuck, ``x`` (rows, cols) the
    position across the bit in radii (−1..1), ``alpha`` (rows, cols) coverage 0..1, ``half`` [sprite px]."""
    s = s0 + step * np.arange(-margin, int((s1 - s0) / step) + margin + 1, dtype=np.float32)
    t = np.maximum(s, 0) / a  # metres along the axis
    rad = np.where(t < style.cone_len_m, style.bit_radius_m * (t / style.cone_len_m) ** style.tip_power,
                   style.bit_radius_m)
    taper = np.clip((t - style.bit_len_m) / 0.6e-3, 0, 1)
    rad = rad + taper * (style.chuck_radius_m - style.bit_radius_m)
    rad_px = rad * g * depth_tip / np.maximum(depth_tip + ddepth * t, 0.05) / step
    inside = (s >= max(s0, 0.0)) & (s <= s1)
    half = int(np.ceil(rad_px[inside].max(initial=1.0))) + margin
    d = np.arange(-half, half + 1, dtype=np.float32)[None, :]
    rp = rad_px[:, None]
    x = np.clip(d / np.maximum(rp, 1e-3), -1, 1)
    alpha = np.clip(rp - np.abs(d) + 0.5, 0, 1) * inside[:, None]
    return t, taper, x, alpha, half


def drill_sprite(style, a: float, g: float, ddepth: float, depth_tip: float, s0: float, s1: float,
                margin: int, step: float, phase: float) -> tuple[np.ndarray, int]:
    """Premultiplied BGRA (float32, alpha in 0..255) of the bit in bit coordinates.

    Row i ↔ distance ``s = s0 + step (i − margin)`` [px] from the apex along the projected axis;
    column j ↔ signed distance ``d = step (j − half)`` [px] across it. Rows outside [s0, s1] are
    transparent. ``a``: projected px per m along the axis; ``g``: px per m across at the tip depth;
    ``ddepth``: depth change per m along the axis; ``step``: image px per sprite px.
    """
    t_all, taper_all, x_all, alpha_all, half = sprite_geometry(style, a, g, ddepth, depth_tip, s0, s1, margin, step)
    pre = np.zeros(x_all.shape + (4,), np.float32)
    pre[..., 3] = alpha_all * 255.0
    # Shading only where the bit covers the sprite (alpha > 0): outside that box every term is multiplied by
    # alpha = 0 (and each term is ≥ 0), so the box's values are the whole sprite's and the rest stay 0.
    r0, r1 = _row_span(alpha_all.any(1), len(t_all))
    c0, c1 = _row_span(alpha_all.any(0), x_all.shape[1])
    if r1 <= r0:
        return pre, half
    t, taper = t_all[r0:r1], taper_all[r0:r1]
    x, alpha = np.ascontiguousarray(x_all[r0:r1, c0:c1]), alpha_all[r0:r1, c0:c1]
    nz = np.sqrt(1 - x * x)
    # Each shading term only on the rows it changes (contiguous, since t grows with the row):
    # the same elementwise operations as on the whole sprite, so the same values.
    n_rows = len(t)
    if style.bit_len_m > float(t_all[0]):
        inten = 0.25 + 0.55 * nz + 0.2 * x * np.sign(style.spec_pos)
        inten = inten + style.spec_gain * np.exp(-(((x - style.spec_pos) / style.spec_width) ** 2))
        b0, b1 = _row_span((t > 0.4 * style.cone_len_m) & (t < style.bit_len_m), n_rows)  # fluted bit
        if b1 > b0:
            xb, tb = x[b0:b1], t[b0:b1, None]
            flute = 0.5 + 0.5 * np.cos(2 * (np.arcsin(xb) - 2 * np.pi * tb / style.flute_pitch_m) + phase)
            inten[b0:b1] = inten[b0:b1] * (1 - style.flute_depth * flute ** 3)
        c_0, c_1 = _row_span(t < style.cone_len_m, n_rows)  # cone: the first rows
        inten[c_0:c_1] = inten[c_0:c_1] * 0.85 + 0.1 * (1 - np.abs(x[c_0:c_1]))
    else:
        inten = np.zeros_like(x)
    k0 = _row_span(taper > 0, n_rows)[0]  # chuck: rows k0 ..
    if k0 < n_rows:
        xc = x[k0:]
        inten = inten.astype(np.result_type(inten, xc), copy=False)
        inten[k0:] = 0.35 + 0.45 * nz[k0:] + 0.3 * np.exp(-(((xc + 0.3) / 0.3) ** 2))
    pre[r0:r1, c0:c1, :3] = inten[..., None] * np.asarray(style.metal, np.float32) * alpha[..., None]
    return pre, half


def _row_span(mask: np.ndarray, n: int) -> tuple[int, int]:
    """``(first, stop)`` of the True rows of a contiguous 1-D ``mask``; ``(n, n)`` when there are none."""
    idx = np.flatnonzero(mask)
    return (int(idx[0]), int(idx[-1]) + 1) if len(idx) else (n, n)


def blur_rows(pre: np.ndarray, sig0: float, sig1: float) -> np.ndarray:
    """Gaussian blur whose σ [px] goes linearly from sig0 (first row) to sig1 (last row)."""
    b0 = cv2.GaussianBlur(pre, (0, 0), max(sig0, 0.3))
    if abs(sig1 - sig0) < 0.5:
        return b0
    b1 = cv2.GaussianBlur(pre, (0, 0), max(sig1, 0.3))
    w = np.linspace(0, 1, pre.shape[0], dtype=np.float32)[:, None, None]
    return b0 * (1 - w) + b1 * w


def composite(frame: np.ndarray, pre: np.ndarray, M: np.ndarray) -> None:
    """Warp a premultiplied BGRA sprite with affine ``M`` (sprite -> image px) and blend it in place."""
    h, w = frame.shape[:2]
    pts = np.array([[0, 0, 1], [pre.shape[1], 0, 1], [0, pre.shape[0], 1], [pre.shape[1], pre.shape[0], 1]])
    box = pts @ M.T
    x0, y0 = np.clip(np.floor(box.min(0)).astype(int), 0, [w, h])
    x1, y1 = np.clip(np.ceil(box.max(0)).astype(int) + 1, 0, [w, h])
    if x1 <= x0 or y1 <= y0:
        return
    Mr = M.copy()
    Mr[:, 2] -= [x0, y0]
    warped = cv2.warpAffine(np.clip(pre, 0, 255).astype(np.uint8), Mr, (int(x1 - x0), int(y1 - y0)),
                            flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    inv = cv2.merge([255 - warped[..., 3]] * 3)
    roi = frame[y0:y1, x0:x1]
    frame[y0:y1, x0:x1] = cv2.add(cv2.multiply(roi, inv, scale=1.0 / 255.0), warped[..., :3])
