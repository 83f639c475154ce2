"""The camera overlays the console draws, in the image the operator sees: with a lens, the real-FoV
rectangle and the θ_safe cone (defined in undistorted, pinhole coordinates) put through the lens.

Pure functions of the camera model (:class:`~controller.kinematics.camera.Intrinsics`); the lens is
``controller.kinematics.distortion``'s plumb-bob forward model (``cv2.projectPoints``'), so a straight
edge of the FoV rectangle becomes the curve the camera image shows it as.
"""

from __future__ import annotations

import math

import numpy as np

from controller.kinematics.camera import THETA_SAFE_RAD, Intrinsics
from controller.kinematics.distortion import distort_pixels

__all__ = ["OUTLINE_SAMPLES", "fov_outline", "lens_overlay", "safe_cone_outline"]

OUTLINE_SAMPLES = 32  # points per rectangle edge; four times as many round the cone


def fov_outline(K: Intrinsics, n: int = OUTLINE_SAMPLES) -> np.ndarray:
    """The real-FoV rectangle, centred on the principal point, as a closed loop of pinhole pixels
    (4n, 2) [px] (column, row), ``n`` per edge, clockwise from the top-left corner."""
    hw, hh = K.fov_width / 2, K.fov_height / 2
    corners = np.array([[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh]])
    s = np.arange(n)[:, None] / n
    edges = [corners[i] + s * (corners[(i + 1) % 4] - corners[i]) for i in range(4)]
    return np.concatenate(edges) + [K.cx, K.cy]


def safe_cone_outline(K: Intrinsics, theta_safe_rad: float = THETA_SAFE_RAD, n: int = 4 * OUTLINE_SAMPLES) -> np.ndarray:
    """The θ_safe cone's image, the ellipse of radii ``fx·tan θ``, ``fy·tan θ`` about the principal
    point, as ``n`` pinhole pixels (n, 2) [px] (column, row)."""
    a = 2 * np.pi * np.arange(n) / n
    r = math.tan(theta_safe_rad)
    return np.stack([K.cx + K.fx * r * np.cos(a), K.cy + K.fy * r * np.sin(a)], axis=1)


def lens_overlay(K: Intrinsics, theta_safe_rad: float = THETA_SAFE_RAD) -> dict | None:
    """``{"fov": [[col, row], ...], "cone": [...]}``: both outlines through the lens, full-resolution image
    pixels [px] rounded to 0.01 px; None for a pinhole (the page draws its rectangle and ellipse)."""
    if not K.distorted:
        return None
    out = {}
    for name, pts in (("fov", fov_outline(K)), ("cone", safe_cone_outline(K, theta_safe_rad))):
        out[name] = np.round(distort_pixels(pts, K.matrix, K.distortion), 2).tolist()
    return out
