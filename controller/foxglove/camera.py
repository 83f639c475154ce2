"""The camera's model and overlays for Foxglove's Image panel: ``foxglove.CameraCalibration`` from
the pinhole :class:`~controller.kinematics.camera.Intrinsics` and ``foxglove.ImageAnnotations``
(real-FoV rectangle, θ_safe circle, tracked and predicted tip, recent tracked path).

Pixels: the controller's centre-adjusted full-resolution (u, v) [px]; the recorded image may be
smaller (``width`` × ``height`` [px]), so everything is scaled to it.
"""

from __future__ import annotations

import math

from foxglove.messages import (
    CameraCalibration,
    CircleAnnotation,
    Color,
    ImageAnnotations,
    Point2,
    PointsAnnotation,
    PointsAnnotationType,
)

from controller.foxglove.convert import timestamp
from controller.kinematics.camera import DEFAULT_INTRINSICS, THETA_SAFE_RAD, Intrinsics

__all__ = ["camera_calibration", "image_annotations", "to_image_px"]

GREEN = Color(r=0.2, g=0.9, b=0.3, a=1.0)
ORANGE = Color(r=1.0, g=0.6, b=0.1, a=1.0)
RED = Color(r=1.0, g=0.2, b=0.2, a=1.0)
CYAN = Color(r=0.2, g=0.8, b=1.0, a=1.0)
CLEAR = Color(r=0.0, g=0.0, b=0.0, a=0.0)


def _scale(K: Intrinsics, width: int | None, height: int | None) -> tuple[float, float, int, int]:
    w, h = width or K.width, height or K.height
    return w / K.width, h / K.height, w, h


def camera_calibration(t: float, frame_id: str, K: Intrinsics = DEFAULT_INTRINSICS, width: int | None = None,
                       height: int | None = None) -> CameraCalibration:
    """Pinhole calibration of an image of ``width`` × ``height`` [px] (default: full resolution), no distortion.

    ``frame_id`` the optical frame (+z along the optical axis)."""
    sx, sy, w, h = _scale(K, width, height)
    fx, fy, cx, cy = K.fx * sx, K.fy * sy, K.cx * sx, K.cy * sy
    return CameraCalibration(timestamp=timestamp(t), frame_id=frame_id, width=w, height=h,
                             distortion_model="plumb_bob", D=[0.0] * 5,
                             K=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
                             R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                             P=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0])


def to_image_px(uv, K: Intrinsics = DEFAULT_INTRINSICS, width: int | None = None,
                height: int | None = None) -> tuple[float, float]:
    """Centre-adjusted full-resolution (u, v) [px] -> (column, row) of the recorded image [px]."""
    sx, sy, _, _ = _scale(K, width, height)
    return (uv[0] + K.cx) * sx, (uv[1] + K.cy) * sy


def _pt(uv, K, w, h) -> Point2:
    c, r = to_image_px(uv, K, w, h)
    return Point2(x=float(c), y=float(r))


def _usable(uv) -> bool:
    return uv is not None and all(x is not None and math.isfinite(x) for x in uv)


def image_annotations(t: float, tracked=None, predicted=None, path=(), K: Intrinsics = DEFAULT_INTRINSICS,
                      width: int | None = None, height: int | None = None,
                      theta_safe: float = THETA_SAFE_RAD) -> ImageAnnotations:
    """Overlays at time ``t`` [s]: the real-FoV rectangle and the ``theta_safe`` [rad] circle (always), the
    ``tracked`` tip (tracker, green), the ``predicted`` one (estimated model, orange) and the recent
    tracked ``path`` (cyan), each a centre-adjusted (u, v) [px] or None."""
    stamp = timestamp(t)
    hw, hh = K.fov_width / 2, K.fov_height / 2
    rect = [(-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)]
    sx, _, _, _ = _scale(K, width, height)
    points = [PointsAnnotation(timestamp=stamp, type=PointsAnnotationType.LineLoop, thickness=2.0,
                               points=[_pt(p, K, width, height) for p in rect], outline_color=RED, fill_color=CLEAR)]
    circles = [CircleAnnotation(timestamp=stamp, position=_pt((0.0, 0.0), K, width, height),
                                diameter=2 * K.fx * math.tan(theta_safe) * sx, thickness=2.0,
                                outline_color=RED, fill_color=CLEAR)]
    path = [p for p in path if _usable(p)]
    if len(path) >= 2:
        points.append(PointsAnnotation(timestamp=stamp, type=PointsAnnotationType.LineStrip, thickness=2.0,
                                       points=[_pt(p, K, width, height) for p in path], outline_color=CYAN,
                                       fill_color=CLEAR))
    for uv, color in ((tracked, GREEN), (predicted, ORANGE)):
        if _usable(uv):
            circles.append(CircleAnnotation(timestamp=stamp, position=_pt(uv, K, width, height), diameter=24.0 * sx,
                                            thickness=3.0, outline_color=color, fill_color=CLEAR))
    return ImageAnnotations(circles=circles, points=points)
