"""What only the twin knows: the real tip against the real camera, published on ``fovcam/<system>/twin/truth``.

JSON, one object per message (≥ 30 Hz): ``t`` [s] (the twin's ROS clock, that of its joint states and
images), ``in_real_fov`` (bool: the true tip projects inside the real FoV rectangle), ``theta_deg`` [deg]
(the true tip's angle to the true optical axis), ``u``/``v`` (the true centre-adjusted tip pixel [px],
null behind the camera), ``focus_m`` [m] (true camera → tip distance), ``in_focus`` (bool: within
the focus band).
"""

from __future__ import annotations

import math

from controller.kinematics import camera
from controller.kinematics.camera import Intrinsics

__all__ = ["truth"]


def truth(t: float, true_model, K: Intrinsics, focus: tuple[float, float]) -> dict:
    """The truth message at time ``t`` [s] of a true :class:`~controller.kinematics.model.ModelState`
    (R1 tip, R2 camera), intrinsics ``K`` and ``focus`` = (distance, band) [m]."""
    p_c = camera.camera_point(true_model.rotation_matrix(1), true_model.translation(1), true_model.translation(0))
    uv = camera.project_camera(p_c, K)
    dist = math.sqrt(float(p_c @ p_c))
    return {"t": float(t), "in_real_fov": bool(camera.in_real_fov(uv, K)),
            "theta_deg": math.degrees(camera.angle_of(p_c)),
            "u": None if uv is None else float(uv[0]), "v": None if uv is None else float(uv[1]),
            "focus_m": dist, "in_focus": bool(abs(dist - focus[0]) <= focus[1])}
