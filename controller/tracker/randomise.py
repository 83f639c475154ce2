r"""Domain randomisation beyond the renderer's basic style: distractors, occluders, motion blur, colour fringes.

:class:`Extras` (drawn by :meth:`Extras.random`) rides on :class:`~controller.tracker.render.Style`
(``style.extras``; None = none of this, as in the simulator). The renderer calls

* :func:`draw_distractors` on the specimen background (before its depth-of-field blur): shaft-like
  structures that are not the drill: thin wires (curves, dark or bright), other instruments (metal
  bars with a specular streak crossing the whole image, so no second tip is in view) and straight
  high-contrast edges (a half-plane brighter or darker);
* :func:`after_drill` on the composited frame: occluders (blood-like dark-red, smoke-like grey
  translucent, debris specks) kept :data:`APEX_CLEAR_PX` away from the tip, so the label stays
  "visible", over the shaft and the background; then motion blur (a line kernel, centred, so the
  apex stays the centre of its smear) and lateral chromatic aberration (red and blue scaled about
  the image centre by ±``chroma`` of the radius).

All sizes in full-resolution pixels unless stated.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

APEX_CLEAR_PX = 30.0  # occluders keep this far from the apex [full-res px]


@dataclass
class Extras:
    """Per-frame randomisation drawn by :meth:`random` (fractions are of the image size)."""

    wires: list = field(default_factory=list)  # (points (k, 2) as fractions, width px, BGR)
    bars: list = field(default_factory=list)  # (p0, p1 fractions, radius px, grey, streak position)
    edges: list = field(default_factory=list)  # (point fraction, normal angle rad, gain)
    blobs: list = field(default_factory=list)  # (kind, centre fraction, radius px, opacity)
    motion_px: float = 0.0  # motion blur length
    motion_angle: float = 0.0  # [rad]
    chroma: float = 0.0  # lateral colour shift at the image corner, as a fraction of the radius

    @classmethod
    def random(cls, rng: np.random.Generator) -> Extras:
        ex = cls()
        for _ in range(int(rng.choice([0, 0, 1, 2, 3]))):
            a, b = rng.uniform(-0.2, 1.2, 2), rng.uniform(-0.2, 1.2, 2)
            ctrl = (a + b) / 2 + rng.normal(0, 0.25, 2)
            s = np.linspace(0, 1, 24)[:, None]
            pts = (1 - s) ** 2 * a + 2 * s * (1 - s) * ctrl + s ** 2 * b
            col = tuple(float(c) for c in (rng.uniform(10, 70, 3) if rng.random() < 0.6 else rng.uniform(170, 250, 3)))
            ex.wires.append((pts, float(rng.uniform(2, 14)), col))
        if rng.random() < 0.3:
            ang = rng.uniform(0, np.pi)
            d = np.array([np.cos(ang), np.sin(ang)]) * 2.0
            c = rng.uniform(0.1, 0.9, 2)
            ex.bars.append((c - d, c + d, float(rng.uniform(15, 90)), float(rng.uniform(90, 230)),
                            float(rng.uniform(-0.6, 0.6))))
        if rng.random() < 0.3:
            ex.edges.append((rng.uniform(0.1, 0.9, 2), float(rng.uniform(0, 2 * np.pi)), float(rng.uniform(0.35, 1.8))))
        for _ in range(int(rng.choice([0, 0, 0, 1, 2, 4]))):
            ex.blobs.append((str(rng.choice(["blood", "smoke", "debris"])), rng.uniform(0, 1, 2),
                             float(rng.uniform(15, 220)), float(rng.uniform(0.3, 0.95))))
        if rng.random() < 0.35:
            ex.motion_px, ex.motion_angle = float(rng.uniform(2, 12)), float(rng.uniform(0, np.pi))
        if rng.random() < 0.4:
            ex.chroma = float(rng.uniform(0.0005, 0.0025))
        return ex


def draw_distractors(bg: np.ndarray, ex: Extras, rng: np.random.Generator) -> None:
    """Wires, instrument bars and edges on a background image (any resolution; fractions scale), in place."""
    h, w = bg.shape[:2]
    s = w / 1920.0
    size = np.array([w, h], float)
    for pts, width, col in ex.wires:
        p = np.round(pts * size).astype(np.int32)
        cv2.polylines(bg, [p], False, col, max(int(width * s), 1), cv2.LINE_AA)
    for p0, p1, radius, grey, streak in ex.bars:
        _bar(bg, np.asarray(p0) * size, np.asarray(p1) * size, radius * s, grey, streak)
    for c, ang, gain in ex.edges:
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        side = (xx - c[0] * w) * np.cos(ang) + (yy - c[1] * h) * np.sin(ang)
        m = np.clip(side / max(2.0 * s, 0.5), 0, 1)[..., None]
        bg[:] = np.clip(bg * (1 + (gain - 1) * m), 0, 255).astype(np.uint8)


def _bar(bg: np.ndarray, p0: np.ndarray, p1: np.ndarray, radius: float, grey: float, streak: float) -> None:
    """A shaded metal cylinder from p0 to p1 [px of ``bg``] with a specular streak, in place."""
    h, w = bg.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    e = (p1 - p0) / max(np.linalg.norm(p1 - p0), 1e-9)
    d = ((xx - p0[0]) * -e[1] + (yy - p0[1]) * e[0]) / max(radius, 1.0)
    inside = np.clip(radius * (1 - np.abs(d)) + 0.5, 0, 1)
    x = np.clip(d, -1, 1)
    inten = 0.3 + 0.5 * np.sqrt(1 - x * x) + 0.9 * np.exp(-(((x - streak) / 0.15) ** 2))
    col = (grey * inten)[..., None] * np.array([1.0, 1.0, 1.03], np.float32)
    a = inside[..., None]
    bg[:] = np.clip(bg * (1 - a) + col * a, 0, 255).astype(np.uint8)


_BLOB_BGR = {"blood": (20, 15, 110), "smoke": (200, 200, 200), "debris": (90, 120, 150)}


def after_drill(frame: np.ndarray, ex: Extras, apex: np.ndarray | None, rng: np.random.Generator) -> np.ndarray:
    """Occluders (kept clear of ``apex`` [px], None: anywhere), motion blur, chromatic aberration."""
    h, w = frame.shape[:2]
    for kind, c, radius, opacity in ex.blobs:
        centre = np.asarray(c) * [w, h]
        if apex is not None and np.linalg.norm(centre - apex) < radius + APEX_CLEAR_PX:
            continue
        _blob(frame, kind, centre, radius, opacity, rng, apex)
    if ex.motion_px >= 1.0:
        n = int(np.ceil(ex.motion_px)) | 1
        k = np.zeros((n, n), np.float32)
        c = n // 2
        dx, dy = np.cos(ex.motion_angle) * ex.motion_px / 2, np.sin(ex.motion_angle) * ex.motion_px / 2
        cv2.line(k, (int(round(c - dx)), int(round(c - dy))), (int(round(c + dx)), int(round(c + dy))), 1.0, 1)
        frame = cv2.filter2D(frame, -1, k / k.sum())
    if ex.chroma > 0:
        b, g, r = cv2.split(frame)
        r = _scale_about_centre(r, 1 + ex.chroma)
        b = _scale_about_centre(b, 1 - ex.chroma)
        frame = cv2.merge([b, g, r])
    return frame


def _blob(frame, kind: str, centre, radius: float, opacity: float, rng: np.random.Generator, apex) -> None:
    """One irregular occluder blended in place (a blurred union of a few discs)."""
    h, w = frame.shape[:2]
    x0, y0 = np.clip((centre - 2 * radius).astype(int), 0, [w, h])
    x1, y1 = np.clip((centre + 2 * radius).astype(int) + 1, 0, [w, h])
    if x1 <= x0 or y1 <= y0:
        return
    mask = np.zeros((y1 - y0, x1 - x0), np.float32)
    n = 1 if kind == "debris" else int(rng.integers(2, 6))
    for _ in range(n):
        off = rng.normal(0, 0.4 * radius, 2) if n > 1 else np.zeros(2)
        r = radius * (rng.uniform(0.4, 0.9) if n > 1 else rng.uniform(0.05, 0.25))
        cv2.circle(mask, tuple(int(v) for v in centre + off - [x0, y0]), max(int(r), 1), 1.0, -1, cv2.LINE_AA)
    mask = cv2.GaussianBlur(mask, (0, 0), max(radius * (0.25 if kind == "smoke" else 0.04), 0.8))
    if apex is not None:  # never over the tip, whatever the blur spread
        yy, xx = np.mgrid[y0:y1, x0:x1]
        mask[np.hypot(xx - apex[0], yy - apex[1]) < APEX_CLEAR_PX] = 0.0
    a = (mask * opacity * (0.6 if kind == "smoke" else 1.0))[..., None]
    col = np.asarray(_BLOB_BGR[kind], np.float32) * rng.uniform(0.7, 1.2, 3)
    roi = frame[y0:y1, x0:x1].astype(np.float32)
    frame[y0:y1, x0:x1] = np.clip(roi * (1 - a) + col * a, 0, 255).astype(np.uint8)


def _scale_about_centre(ch: np.ndarray, k: float) -> np.ndarray:
    h, w = ch.shape
    M = np.array([[k, 0, (1 - k) * (w - 1) / 2], [0, k, (1 - k) * (h - 1) / 2]], np.float32)
    return cv2.warpAffine(ch, M, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
