"""Training crops: where a 224×224 crop is taken, its own visible/partial/absent status, and the
paper's augmentations (rotate ±30°, rescale 0.8–1.25, blur, colour shift, gamma, brightness,
contrast). Pixel units are those of the 576×576 network input. Used by :mod:`.train`.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from controller.tracker.dataset import NET_SIZE

CROP = 224
_ONES = np.ones((NET_SIZE, NET_SIZE), np.uint8)
CROP_MARGIN = 6.0  # apex this far [576-px] outside the crop/image -> "absent" crop (≈ ABSENT_MARGIN_PX = 20 full-res px)


def _entry_point(tip: np.ndarray, e: np.ndarray, size: int = NET_SIZE) -> np.ndarray | None:
    """First point of the shaft ray ``tip + s e`` (s ≥ 0) inside the image, or None."""
    s = np.arange(0.0, 3000.0, 2.0)
    pts = tip[None] + s[:, None] * e[None]
    ok = np.all((pts >= 0) & (pts <= size - 1), 1)
    return pts[int(np.argmax(ok))] if ok.any() else None


def _crop_centre(xy, axis, status, rng: np.random.Generator, crop: int, p_tip: float, p_shaft: float):
    """Where to take a crop: (src point, its place in the crop, kind).

    "tip": the apex anywhere in the crop (visible frames); "edge": tip-absent frames whose shaft
    enters the image, a crop around the entry point (the "apex just outside the frame" look, the
    real border inside the crop); "shaft": a crop through the shaft, its border cutting it 2–60 px
    short of the apex or further up to the chuck; "random".
    """
    has_tip = xy is not None and not np.isnan(xy[0]) and status == 0
    has_axis = axis is not None and not np.isnan(axis[0])
    r = rng.random()
    if has_tip and r < p_tip:
        return np.asarray(xy, float), rng.uniform(1, crop - 2, 2), "tip"
    if not has_axis:
        return rng.uniform(0, NET_SIZE, 2), np.array([crop / 2, crop / 2]), "random"
    tip, far = np.asarray(axis[:2], float), np.asarray(axis[4:6], float)
    e = (far - tip) / max(np.linalg.norm(far - tip), 1e-6)
    if status == 2 and (xy is None or np.isnan(xy[0])) and r < 0.6:
        q = _entry_point(tip, e)
        if q is not None:
            return q, rng.uniform(0.1 * crop, 0.9 * crop, 2), "edge"
    if r < p_tip + p_shaft or (status != 0 and r < 0.85):
        far_l = rng.random() < 0.5  # near the apex, or anywhere up to the chuck (its corners look tip-like)
        for _ in range(20):
            q = tip + e * (rng.uniform(60, 800) if far_l else rng.uniform(2, 60))
            c = q + rng.uniform(-crop / 2, crop / 2, 2) * 0.9
            lo = c - crop / 2
            if not np.all((tip >= lo - 1) & (tip <= lo + crop)) and np.all((q >= 0) & (q < NET_SIZE)):
                return c, np.array([crop / 2, crop / 2]), "shaft"
    return rng.uniform(0, NET_SIZE, 2), np.array([crop / 2, crop / 2]), "random"


def _outside(p: np.ndarray, lo: float, hi: float) -> float:
    """Distance of point p from the square [lo, hi]² (0 inside)."""
    d = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    return float(np.hypot(*d))


def crop_status(axis, M: np.ndarray, crop: int, margin: float = CROP_MARGIN) -> int:
    """Visible (0) / partial (1) / absent (2) of the tip in a crop ``M`` (576 px -> crop px).

    Same rule as :func:`~controller.tracker.render.tip_status` with "in the image" meaning inside
    both the crop and the 576×576 image: visible when the apex and the point 0.2 mm back are in,
    absent when the apex is more than ``margin`` px out, partial otherwise.
    """
    if axis is None or np.isnan(axis[0]):
        return 2
    apex, back = np.asarray(axis[:2], float), np.asarray(axis[2:4], float)
    ca, cb = M[:, :2] @ apex + M[:, 2], M[:, :2] @ back + M[:, 2]
    lo, hi = -0.5, NET_SIZE - 0.5
    inside = (_outside(ca, -0.5, crop - 0.5) == 0 and _outside(cb, -0.5, crop - 0.5) == 0
              and _outside(apex, lo, hi) == 0 and _outside(back, lo, hi) == 0)
    if inside:
        return 0
    if max(_outside(ca, -0.5, crop - 0.5), _outside(apex, lo, hi)) > margin:
        return 2
    return 1


def augment_crop(img: np.ndarray, xy, rng: np.random.Generator, crop: int = CROP, p_tip: float = 0.8,
                 axis=None, p_shaft: float = 0.12, status: int | None = None):
    """One augmented crop (crop×crop×3 uint8), the tip in crop pixels (or None) and the crop's status.

    Crops (:func:`_crop_centre`): 80 % contain the tip on visible frames, 12 % are hard negatives
    along the shaft with the apex outside the crop, the rest random; on tip-absent frames whose
    shaft enters the image 60 % are centred near the entry point. The status (0 visible, 1 partial,
    2 absent; :func:`crop_status`) decides the target: partial crops are left out of the loss.
    """
    if status is None:
        status = 0 if (xy is not None and not np.isnan(xy[0])) else 2
    ang = math.radians(rng.uniform(-30, 30)) if rng.random() < 0.7 else 0.0
    sc = math.exp(rng.uniform(math.log(0.8), math.log(1.25))) if rng.random() < 0.7 else 1.0
    ca, sa = sc * math.cos(ang), sc * math.sin(ang)
    A = np.array([[ca, -sa], [sa, ca]])
    src, dst, _ = _crop_centre(xy, axis, status, rng, crop, p_tip, p_shaft)
    t = dst - A @ src
    M = np.hstack([A, t[:, None]])
    # outside the image: grey 128, i.e. ~0 after normalisation, like the convs' zero padding at real borders
    out = cv2.warpAffine(img, M, (crop, crop), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=(128, 128, 128))
    if axis is not None and not np.isnan(axis[0]):
        cst = crop_status(axis, M, crop)
    else:  # no drill geometry: the frame status, restricted to the crop
        cst = 2
        if xy is not None and not np.isnan(xy[0]):
            q = A @ np.asarray(xy, float) + t
            cst = 0 if (-0.5 <= q[0] < crop - 0.5 and -0.5 <= q[1] < crop - 0.5) else 2
    p = None
    if cst == 0:
        q = A @ np.asarray(axis[:2] if axis is not None and not np.isnan(axis[0]) else xy, float) + t
        p = (float(q[0]), float(q[1]))
    if rng.random() < 0.3:
        out = cv2.GaussianBlur(out, (0, 0), rng.uniform(0.4, 1.8))
    gamma = rng.uniform(0.7, 1.4)
    contrast, bright = rng.uniform(0.7, 1.3), rng.uniform(-30, 30)
    shift = rng.uniform(-18, 18, 3)
    lut = np.arange(256, dtype=np.float32)
    lut = 255.0 * (lut / 255.0) ** gamma
    luts = [np.clip((lut - 128) * contrast + 128 + bright + s, 0, 255).astype(np.uint8) for s in shift]
    out = cv2.merge([cv2.LUT(out[..., c], luts[c]) for c in range(3)])
    valid = cv2.warpAffine(_ONES, M, (crop, crop), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                           borderValue=0)
    if not valid.all():  # beyond the real image border stays grey 128 (≈ the convs' zero padding)
        out[valid == 0] = 128
    return out, p, cst
