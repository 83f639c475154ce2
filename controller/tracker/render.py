r"""Synthetic microscope-camera renderer: drill bit over a textured specimen (numpy + OpenCV, no torch).

Geometry (SI units, world z up):

* camera pose ``x_cam`` (unit dual quaternion): the optical axis is −k of the camera frame, a
  centre-adjusted pixel (u, v) is the camera-frame point ``u s_x i + v s_y j − f k``
  (:mod:`controller.kinematics.camera`);
* tip pose ``x_tip``: translation at the drill tip, +k along the bit from chuck to tip, so the bit
  extends from the tip along −k of the tip frame (cone ~1.5 mm, cylinder Ø 0.5–1 mm, chuck Ø ~5 mm
  further up);
* specimen: textured plane ``z = surface_z`` [m] (default: 15 mm below the tip).

Pipeline per frame (≈ 20–30 ms at 1920×1080 on one core):

1. background at ½ or ¼ resolution: the plane's homography applied to a periodic texture from a
   pre-generated bank (:class:`TextureBank`), optional soft drill shadow, depth-of-field blur
   (σ grows with |depth − focus|, ``Style.focus_m``, the paper's 0.405 m by default), bilinear upsampling;
2. drill (:mod:`controller.tracker.drill`): a "sprite" in bit coordinates (rows along the projected
   axis, columns across) with metallic shading, a specular streak, helical flutes, cone tip and
   chuck, per-row DoF blur, warped affinely so that its apex lands exactly on
   ``camera.project(x_cam, tip)``; without randomised extras, step 1 runs in a background thread
   meanwhile (OpenCV and numpy release the GIL; neither step draws from ``rng``, so the pixels are
   those of the serial order);
3. lighting gradient × vignetting × gain, sensor noise from a pre-generated bank, JPEG round trip.

The shading is locally orthographic (the FoV is 1.6°); the apex position is exact.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np

from controller.kinematics import camera, dq
from controller.kinematics.axes import drill_axis
from controller.kinematics.camera import DEFAULT_INTRINSICS, FOCUS_DISTANCE_M, Intrinsics
from controller.tracker.camera_effects import camera_effects, window_intrinsics
from controller.tracker.drill import composite, drill_parts
from controller.tracker.lens import apply_lens
from controller.tracker.randomise import Extras, after_drill, draw_distractors
from controller.tracker.textures import TEXEL_M, TEXTURE_KINDS, TextureBank, make_texture  # noqa: F401 (re-exported)

SURFACE_OFFSET_M = 0.015  # default specimen plane: this far below the tip [m]
TIP_BACK_M = 0.2e-3  # "visible" needs the bit's whole last 0.2 mm in the image (apex and this far back)
ABSENT_MARGIN_PX = 20.0  # "absent" needs the apex at least this far outside the image [full-res px]

VISIBLE, PARTIAL, ABSENT = "visible", "partial", "absent"


@dataclass
class Style:
    """Per-frame appearance parameters (all drawn by :meth:`random`)."""

    texture: int = 0
    tex_scale: float = 1.0  # texture magnification
    tex_rot: float = 0.0  # [rad]
    tex_shift: tuple[float, float] = (0.0, 0.0)  # [texels]
    bit_radius_m: float = 0.35e-3
    cone_len_m: float = 1.5e-3
    bit_len_m: float = 15e-3  # tip to chuck
    chuck_radius_m: float = 2.5e-3
    metal: tuple[float, float, float] = (180.0, 180.0, 185.0)  # BGR albedo
    spec_pos: float = 0.3  # streak position across the bit, in radii (−1..1)
    spec_width: float = 0.18
    spec_gain: float = 1.0
    flute_pitch_m: float = 2.5e-3
    flute_depth: float = 0.35
    dof_px_per_mm: float = 0.4  # blur σ [full-res px] per mm of defocus
    focus_m: float = FOCUS_DISTANCE_M  # the camera's focus distance [m] (a rig's [camera] focus_distance_m)
    shadow: tuple[float, float] | None = None  # shadow offset [px] (col, row) or None
    gain: float = 1.0
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)
    gradient: tuple[float, float] = (0.0, 0.0)  # relative brightness slope across the image
    vignette: float = 0.3
    noise: float = 0.5
    jpeg_quality: int | None = 85
    tip_power: float = 1.0  # cone radius ∝ (distance from apex / cone length)^tip_power: < 1 blunt, > 1 sharp
    extras: Extras | None = None  # distractors, occluders, motion blur, colour fringes (randomise.py)

    @classmethod
    def random(cls, rng: np.random.Generator, n_textures: int) -> Style:
        grey = rng.uniform(120, 215)
        return cls(
            texture=int(rng.integers(n_textures)), tex_scale=float(rng.uniform(0.6, 1.6)),
            tex_rot=float(rng.uniform(0, 2 * np.pi)), tex_shift=tuple(rng.uniform(0, 1024, 2)),
            bit_radius_m=float(rng.uniform(0.25e-3, 0.5e-3)), cone_len_m=float(rng.uniform(1.1e-3, 1.9e-3)),
            bit_len_m=float(rng.uniform(8e-3, 25e-3)), chuck_radius_m=float(rng.uniform(1.5e-3, 3.5e-3)),
            metal=tuple(grey * rng.uniform(0.9, 1.08, 3)), spec_pos=float(rng.uniform(-0.6, 0.6)),
            spec_width=float(rng.uniform(0.08, 0.3)), spec_gain=float(rng.uniform(0.3, 1.4)),
            flute_pitch_m=float(rng.uniform(1.5e-3, 4e-3)), flute_depth=float(rng.uniform(0.0, 0.5)),
            dof_px_per_mm=float(rng.uniform(0.2, 0.6)),
            shadow=tuple(rng.uniform(-250, 250, 2)) if rng.random() < 0.5 else None,
            gain=float(rng.uniform(0.65, 1.3)), tint=tuple(rng.uniform(0.85, 1.15, 3)),
            gradient=tuple(rng.uniform(-0.35, 0.35, 2)), vignette=float(rng.uniform(0.0, 0.6)),
            noise=float(rng.uniform(0.2, 1.0)), jpeg_quality=int(rng.integers(55, 96)),
        )


    @classmethod
    def random_rich(cls, rng: np.random.Generator, n_textures: int) -> Style:
        """:meth:`random` plus the training set's domain randomisation: tip shape, gold / dark / bright
        metals, wider exposure, and :class:`~controller.tracker.randomise.Extras`."""
        st = cls.random(rng, n_textures)
        r = rng.random()
        if r < 0.2:  # titanium-nitride gold
            st.metal = tuple(float(v) for v in np.array([60.0, 150.0, 200.0]) * rng.uniform(0.7, 1.15, 3))
        elif r < 0.35:  # dark (black oxide) or very bright steel
            st.metal = tuple(float(v) for v in np.full(3, rng.choice([rng.uniform(55, 100), rng.uniform(215, 250)]))
                             * rng.uniform(0.95, 1.05, 3))
        st.tip_power = float(rng.uniform(0.6, 1.6))
        st.tex_scale = float(rng.uniform(0.35, 2.0))
        st.gain = float(rng.uniform(0.45, 1.5))
        st.dof_px_per_mm = float(rng.uniform(0.15, 0.9))
        st.noise = float(rng.uniform(0.2, 1.6))
        st.jpeg_quality = int(rng.integers(35, 96))
        st.extras = Extras.random(rng)
        return st


def _outside_distance(uv, K: Intrinsics) -> float:
    """Distance [px] of a centre-adjusted pixel from the image rectangle (0 inside; inf if None)."""
    if uv is None:
        return float("inf")
    col, row = camera.to_image(*uv, K)
    dx = max(-col, 0.0, col - (K.width - 1))
    dy = max(-row, 0.0, row - (K.height - 1))
    return float(np.hypot(dx, dy))


def tip_status(x_cam, x_tip, K: Intrinsics = DEFAULT_INTRINSICS, *, back_m: float = TIP_BACK_M,
               margin_px: float = ABSENT_MARGIN_PX) -> tuple[str, tuple[float, float] | None]:
    """Ground-truth visibility of the drill tip: ``(status, uv_apex_or_None)``.

    * ``"visible"``: the bit's whole last ``back_m`` (the apex and the point ``back_m`` back along
      the bit axis, both via :func:`camera.project`) lies in the image;
    * ``"absent"``: the apex is clearly outside: behind the camera, or more than ``margin_px``
      from the image rectangle;
    * ``"partial"``: anything in between (apex in the image but the tip cut by the border, or apex
      just outside). Training ignores such frames/crops and the evaluation leaves them out.

    ``uv`` is the apex pixel when the apex is in the image (visible or partial), else None.
    """
    tip = dq.translation(x_tip)[1:]
    kdir = drill_axis(dq.rotation(x_tip))
    uv = camera.project(x_cam, tip, K)
    back = camera.project(x_cam, tip - back_m * kdir, K)
    if camera.in_image(uv, K) and camera.in_image(back, K):
        return VISIBLE, uv
    if _outside_distance(uv, K) > margin_px:
        return ABSENT, None
    return PARTIAL, (uv if camera.in_image(uv, K) else None)


def _surface_background(x_cam, style: Style, bank: TextureBank, surface_z: float, K: Intrinsics,
                        q: int) -> tuple[np.ndarray, float]:
    """Specimen plane at 1/q resolution (uint8 BGR) and its depth at the image centre [m]."""
    w, h = K.width // q, K.height // q
    r = dq.rotation(x_cam)
    R = dq.rotation_matrix(r)
    c = dq.translation(x_cam)[1:]
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h], [w / 2, h / 2]], float)
    uv = corners * q - 0.5 * (q - 1) - np.array([K.cx, K.cy])
    rays = np.stack([uv[:, 0] / K.fx, uv[:, 1] / K.fy, -np.ones(5)], 1) @ R.T
    rz = np.where(np.abs(rays[:, 2]) < 1e-6, -1e-6, rays[:, 2])
    lam = np.clip((surface_z - c[2]) / rz, 1e-3, 5.0)
    pts = c[None, :2] + lam[:, None] * rays[:, :2]
    cr, sr = np.cos(style.tex_rot), np.sin(style.tex_rot)
    tex = (pts @ np.array([[cr, -sr], [sr, cr]])) / (TEXEL_M * style.tex_scale) + np.asarray(style.tex_shift)
    H = cv2.getPerspectiveTransform(corners[:4].astype(np.float32), tex[:4].astype(np.float32))
    periodic = getattr(bank, "periodic", None)  # photos (photos.PhotoBank) mirror at the border
    border = cv2.BORDER_WRAP if periodic is None or periodic[style.texture] else cv2.BORDER_REFLECT_101
    bg = cv2.warpPerspective(bank.textures[style.texture], H, (w, h),
                             flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=border)
    return bg, float(lam[4])  # camera-frame rays have k-component −1, so λ is the depth


def _shadow(bg: np.ndarray, p0: np.ndarray, e: np.ndarray, offset, thickness: int, q: int) -> np.ndarray:
    """The drill's soft shadow on the 1/q-resolution background: a blurred line from the apex plus
    ``offset`` [px] (col, row) up the bit direction ``e``, darkening by up to 55 %."""
    sh0 = (p0 + np.asarray(offset)) / q
    sh1 = sh0 + e * 3000 / q
    shadow = np.zeros(bg.shape[:2], np.uint8)
    cv2.line(shadow, tuple(int(v) for v in sh0), tuple(int(v) for v in sh1), 255, thickness, cv2.LINE_AA)
    shadow = cv2.GaussianBlur(shadow, (0, 0), 2.0 + 6.0 / q)
    return (bg * (1.0 - 0.55 / 255.0 * shadow[..., None])).astype(np.uint8)


_POOL: tuple[int, ThreadPoolExecutor] | None = None


def _background_pool() -> ThreadPoolExecutor:
    """The one background thread of this process (a forked child makes its own)."""
    global _POOL
    if _POOL is None or _POOL[0] != os.getpid():
        _POOL = (os.getpid(), ThreadPoolExecutor(1, thread_name_prefix="render-background"))
    return _POOL[1]


def render_scene(x_cam, x_tip, style: Style, bank: TextureBank, *, surface_z: float | None = None,
                 K: Intrinsics = DEFAULT_INTRINSICS, rng: np.random.Generator | None = None,
                 draw_drill: bool = True, return_status: bool = False,
                 window: tuple[int, int, int, int] | None = None):
    """Render one BGR uint8 frame (K.height × K.width) and the true tip pixel.

    Returns ``(frame, uv)`` with ``uv`` the centre-adjusted tip pixel from :func:`camera.project`,
    or None when the tip is behind the camera, outside the image, or ``draw_drill`` is False.
    ``return_status=True`` returns ``(frame, uv, status)`` with status from :func:`tip_status`
    ("visible" / "partial" / "absent"; "absent" when no drill is drawn).

    ``window = (c0, r0, c1, r1)`` [px of K's image] renders only the sub-rectangle ``[c0, c1) × [r0, r1)``
    of that frame: the same scene and lighting (the vignetting of the whole image), its own noise, blur
    grid and JPEG blocks; ``uv`` stays centre-adjusted (the same numbers as for the whole frame) and is
    None unless the tip lies in the window; ``status`` is the whole frame's. Randomised distractors
    (``style.extras``) are drawn in the window's own coordinates. Needs a camera without distortion.
    """
    rng = rng if rng is not None else np.random.default_rng()
    K_full = K
    if window is not None:
        K = window_intrinsics(K, window)
    tip = dq.translation(x_tip)[1:]
    if surface_z is None:
        surface_z = float(tip[2] - SURFACE_OFFSET_M)
    kdir = drill_axis(dq.rotation(x_tip))  # world
    R = dq.rotation_matrix(dq.rotation(x_cam))
    c = dq.translation(x_cam)[1:]
    depth_tip = float(-(R.T @ (tip - c))[2])
    uv = camera.project(x_cam, tip, K)
    axis_z = -R[2, 2]  # world z of the optical axis direction
    depth_bg = (surface_z - c[2]) / axis_z if axis_z < -1e-6 else 1.0  # along the axis [m]
    sig_bg = 0.3 + style.dof_px_per_mm * abs(depth_bg - style.focus_m) * 1e3
    q = 2 if sig_bg < 6.0 else 4  # background resolution divisor: blurrier -> coarser
    p0 = None  # the apex [image px] when the drill is drawn
    if draw_drill and uv is not None:
        far = camera.project(x_cam, tip - 1e-3 * kdir, K)
        if far is not None:
            p0, p1 = np.array(camera.to_image(*uv, K)), np.array(camera.to_image(*far, K))
            a = float(np.linalg.norm(p1 - p0)) * 1e3  # px per m along the axis
            e = (p1 - p0) / max(np.linalg.norm(p1 - p0), 1e-9)
            ddepth = float(-(R.T @ (-kdir))[2])  # depth change per m along the shaft
            g = K.fx / depth_tip

    def background() -> np.ndarray:
        bg, _ = _surface_background(x_cam, style, bank, surface_z, K, q)
        if p0 is not None and style.shadow is not None:
            bg = _shadow(bg, p0, e, style.shadow, max(int(2 * style.bit_radius_m * g / q), 1), q)
        if style.extras is not None:
            draw_distractors(bg, style.extras, rng)
        bg = cv2.GaussianBlur(bg, (0, 0), sig_bg / q)
        return cv2.resize(bg, (K.width, K.height), interpolation=cv2.INTER_LINEAR)

    if p0 is None:
        frame, parts = background(), []
    elif style.extras is not None:  # the distractors draw from rng before the flutes' phase does
        frame = background()
        parts = drill_parts(style, p0, e, a, g, ddepth, depth_tip, K, rng)
    else:  # the background (OpenCV, no rng) in a thread while numpy shades the bit: same pixels
        job = _background_pool().submit(background)
        parts = drill_parts(style, p0, e, a, g, ddepth, depth_tip, K, rng)
        frame = job.result()
    for pre, M in parts:
        composite(frame, pre, M)
    if style.extras is not None:
        frame = after_drill(frame, style.extras, p0, rng)
    frame, uv = apply_lens(frame, uv, K)  # plumb-bob distortion of K, if any (tracker/lens.py)
    frame = camera_effects(frame, style, bank, K, rng, None if window is None else (K_full, window),
                           pool=_background_pool() if style.extras is None else None)
    if not draw_drill or uv is None or not camera.in_image(uv, K):
        uv = None
    if return_status:
        status = tip_status(x_cam, x_tip, K_full)[0] if draw_drill else ABSENT
        return frame, uv, status
    return frame, uv
