"""The lens in the rendered image: the renderer's pinhole frame put through the camera's plumb-bob
distortion (``Intrinsics.distortion``), the same model the controller removes from measured pixels.

``cv2.remap`` with :func:`~controller.kinematics.distortion.distortion_maps`, the maps cached per
camera (two 1920×1080 float32 maps, 16 MB, built once in about 0.5 s). Without distortion the frame
is returned as it is.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from controller.kinematics import camera
from controller.kinematics.camera import Intrinsics
from controller.kinematics.distortion import distort_image, distortion_maps

__all__ = ["apply_lens"]


@lru_cache(maxsize=2)
def _maps(K: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    return distortion_maps(K.matrix, K.distortion, (K.width, K.height))


def apply_lens(frame: np.ndarray, uv: tuple[float, float] | None, K: Intrinsics):
    """``(frame, uv)`` of the pinhole camera ``K`` as its lens shows them: the distorted frame (same shape
    and dtype) and the tip's centre-adjusted image pixel [px] (None stays None)."""
    if not K.distorted:
        return frame, uv
    return distort_image(frame, _maps(K)), camera.distort_uv(uv, K)
