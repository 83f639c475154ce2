r"""Plumb-bob lens distortion (OpenCV's and ROS' ``plumb_bob``): distort and undistort pixels, and the
``cv2.remap`` maps that put a pinhole rendering through the lens.

With normalised coordinates ``x = (col − cx) / fx``, ``y = (row − cy) / fy`` and ``r² = x² + y²``, the
lens maps ``(x, y)`` to

    x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²)
    y_d = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y²) + 2 p2 x y

and the distorted pixel is ``(fx x_d + cx, fy y_d + cy)`` (``cv2.projectPoints``). Undistortion is
``cv2.undistortPoints`` with ``P = K`` (the pixel the same pinhole camera would see without the lens),
iterated to :data:`UNDISTORT_CRITERIA` (round trip below 1e-9 px over a 640×480 image with
k1 = −0.2; OpenCV's default 5 iterations leave 4e-3 px). ``D`` is ``k1, k2, p1, p2, k3`` (5,), pixels
are image (column, row) [px].
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["UNDISTORT_CRITERIA", "distort_image", "distort_normalised_jacobian", "distort_pixels", "distortion_maps",
           "is_distorted", "undistort_pixels"]

UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)


def is_distorted(D) -> bool:
    """True when any coefficient of ``D`` is non-zero."""
    return bool(np.any(np.asarray(D, dtype=np.float64) != 0))


def distort_pixels(pixels, K, D) -> np.ndarray:
    """Where the lens puts the pinhole pixels (N, 2) [px] of the camera ``K`` (3, 3); (N, 2) [px]."""
    p = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    K = np.asarray(K, dtype=np.float64)
    k1, k2, p1, p2, k3 = np.asarray(D, dtype=np.float64).ravel()[:5]
    x = (p[:, 0] - K[0, 2]) / K[0, 0]
    y = (p[:, 1] - K[1, 2]) / K[1, 1]
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([K[0, 0] * xd + K[0, 2], K[1, 1] * yd + K[1, 2]], axis=1)


def distort_normalised_jacobian(x: float, y: float, D) -> np.ndarray:
    """``∂(x_d, y_d)/∂(x, y)`` (2, 2) of the lens at the undistorted normalised point ``(x, y)`` (module
    docstring's formula); its inverse is the Jacobian of undistortion at the distorted point."""
    k1, k2, p1, p2, k3 = np.asarray(D, dtype=np.float64).ravel()[:5]
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    d_radial = 2 * (k1 + r2 * (2 * k2 + 3 * k3 * r2))  # ∂radial/∂(r²) × 2
    cross = x * y * d_radial + 2 * p1 * x + 2 * p2 * y  # ∂x_d/∂y = ∂y_d/∂x
    return np.array([[radial + x * x * d_radial + 2 * p1 * y + 6 * p2 * x, cross],
                     [cross, radial + y * y * d_radial + 6 * p1 * y + 2 * p2 * x]])


def undistort_pixels(pixels, K, D) -> np.ndarray:
    """The pinhole pixels (N, 2) [px] of camera ``K`` that the lens maps to the distorted ``pixels``
    (N, 2) [px]: ``cv2.undistortPoints(pixels, K, D, P=K)``, iterated to :data:`UNDISTORT_CRITERIA`."""
    p = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
    K = np.asarray(K, dtype=np.float64)
    D = np.asarray(D, dtype=np.float64).ravel()
    if not is_distorted(D):
        return p.reshape(-1, 2).copy()
    return cv2.undistortPoints(p, K, D, None, K, criteria=UNDISTORT_CRITERIA).reshape(-1, 2)


def distortion_maps(K, D, size: tuple[int, int], supersample: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """``cv2.remap`` maps (H·s, W·s) float32 that turn a pinhole image of camera ``K`` into what the lens
    shows: output pixel (col, row) samples the pinhole image at ``undistort_pixels((col, row))``.

    Args:
        K: camera matrix (3, 3) [px]; D: ``k1, k2, p1, p2, k3``.
        size: (width, height) of both images [px].
        supersample: ``s`` output samples per pixel and axis, at pixel centres ``(i + 0.5) / s − 0.5``
            (average ``s × s`` blocks for an anti-aliased image); 1 for one sample per pixel.
    """
    w, h = size
    s = int(supersample)
    cols = (np.arange(w * s) + 0.5) / s - 0.5
    rows = (np.arange(h * s) + 0.5) / s - 0.5
    grid = np.stack(np.meshgrid(cols, rows), axis=-1).reshape(-1, 2)
    src = undistort_pixels(grid, K, D).reshape(h * s, w * s, 2).astype(np.float32)
    return src[..., 0], src[..., 1]


def distort_image(image: np.ndarray, maps: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """The pinhole ``image`` through the lens: ``cv2.remap`` with :func:`distortion_maps` (bilinear,
    edge pixels replicated)."""
    return cv2.remap(image, maps[0], maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
