"""The camera's own effects on a rendered frame: lighting gradient, vignetting, gain and tint, sensor
noise and the JPEG round trip (:func:`camera_effects`), and the intrinsics of a window of the image
(:func:`window_intrinsics`) for ``render_scene(window=...)``."""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from controller.kinematics.camera import Intrinsics

__all__ = ["camera_effects", "window_intrinsics"]


def _gain_map(style, K: Intrinsics) -> np.ndarray:
    """Lighting gradient × vignetting × gain × tint of ``style`` (a :class:`~controller.tracker.render.Style`)
    at 1/8 resolution, as uint8 = 64 × gain (h, w, 3)."""
    return _gain_map_of(float(style.gain), tuple(map(float, style.gradient)), float(style.vignette),
                        tuple(map(float, style.tint)), K.width // 8, K.height // 8)


@lru_cache(maxsize=64)  # a run keeps one style: the map is made once (read-only: callers only read it)
def _gain_map_of(gain: float, gradient: tuple, vignette: float, tint: tuple, w: int, h: int) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    xn, yn = (xx - w / 2) / (w / 2), (yy - h / 2) / (h / 2)
    lum = gain * (1 + gradient[0] * xn + gradient[1] * yn)
    lum = lum * (1 - vignette * 0.5 * (xn ** 2 * 0.6 + yn ** 2 * 0.6 + xn ** 2 * yn ** 2 * 0.3))
    out = np.clip(64.0 * lum[..., None] * np.asarray(tint, np.float32), 0, 255).astype(np.uint8)
    out.flags.writeable = False
    return out


def window_intrinsics(K: Intrinsics, window: tuple[int, int, int, int]) -> Intrinsics:
    """``K`` of the sub-image ``[c0, c1) × [r0, r1)`` [px] of K's image (``window = (c0, r0, c1, r1)``)."""
    from dataclasses import replace

    c0, r0, c1, r1 = (int(x) for x in window)
    if not (0 <= c0 < c1 <= K.width and 0 <= r0 < r1 <= K.height):
        raise ValueError(f"window must lie in the {K.width}×{K.height} image with c0 < c1, r0 < r1, got {window}")
    if K.distorted:
        raise ValueError("window rendering needs a camera without distortion (the lens moves pixels across it)")
    return replace(K, width=c1 - c0, height=r1 - r0, cx=K.cx - c0, cy=K.cy - r0)


def camera_effects(frame: np.ndarray, style, bank, K: Intrinsics,
                   rng: np.random.Generator, whole=None, pool=None) -> np.ndarray:
    """Vignetting and gain, sensor noise, JPEG of ``style`` (a :class:`~controller.tracker.render.Style`), the
    noise from ``bank`` (a :class:`~controller.tracker.textures.TextureBank`). ``whole = (K_full, (c0, r0, c1,
    r1))`` when ``frame`` is that window of K_full's image: the gain map is the whole image's, resampled
    exactly as its full-size resize.

    ``pool`` (an executor): the frame's bottom half goes through all three in that thread while this one
    does the top half (:func:`_in_halves`). Gain and noise are per pixel, and the JPEG halves are cut so that
    the decoded pixels are the whole frame's, so the result is the one-thread pass's
    (tests/tracker/test_tracker_camera_effects.py).
    """
    if whole is None:
        gm = cv2.resize(_gain_map(style, K), (K.width, K.height), interpolation=cv2.INTER_LINEAR)
    else:
        (Kf, (c0, r0, _, _)), g8 = whole, _gain_map(style, whole[0])
        sx, sy = g8.shape[1] / Kf.width, g8.shape[0] / Kf.height  # resize: src = (dst + ½)·s − ½
        M = np.array([[sx, 0.0, (c0 + 0.5) * sx - 0.5], [0.0, sy, (r0 + 0.5) * sy - 0.5]])
        gm = cv2.warpAffine(g8, M, (K.width, K.height), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                            borderMode=cv2.BORDER_REPLICATE)
    oy, ox = rng.integers(0, 64, 2)
    noise = bank.noise[oy:oy + K.height, ox:ox + K.width]
    quality = None if style.jpeg_quality is None else int(style.jpeg_quality)

    def effects(r0: int, r1: int) -> np.ndarray:
        out = cv2.multiply(frame[r0:r1], gm[r0:r1], scale=1.0 / 64.0)
        out = cv2.addWeighted(out, 1.0, noise[r0:r1], style.noise, -128.0 * style.noise)
        return out if quality is None else _jpeg(out, quality)

    return _in_halves(effects, frame.shape[0], pool)


def _jpeg(img: np.ndarray, quality: int) -> np.ndarray:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    return cv2.imdecode(buf, cv2.IMREAD_COLOR)


_MCU = 16  # rows of a JPEG MCU with 4:2:0 chroma (OpenCV's default sampling)


def _in_halves(rows, h: int, pool) -> np.ndarray:
    """``rows(0, h)`` for a frame of ``h`` rows, where ``rows(r0, r1)`` processes the frame's rows [r0, r1).

    With ``pool`` (an executor) and ``h`` ≥ 4 MCU rows: ``rows(0, s + 16)`` here and ``rows(s − 16, h)`` in
    ``pool`` at the same time, ``s`` ≈ h/2 on the 16-row MCU grid, each half keeping only its own rows. A JPEG
    round trip in ``rows`` then decodes to the whole frame's pixels: both halves start on the whole image's MCU
    grid, so every block is coded as in the whole image, and the decoder's chroma upsampling, the only step
    that reads across blocks, sees the same neighbours on the rows kept (one MCU row of overlap)."""
    if pool is None or h < 4 * _MCU:
        return rows(0, h)
    split = _MCU * int(round(h / (2 * _MCU)))
    bottom = pool.submit(rows, split - _MCU, h)
    top = rows(0, split + _MCU)
    out = np.empty((h,) + top.shape[1:], top.dtype)
    out[:split] = top[:split]
    out[split:] = bottom.result()[_MCU:]
    return out
