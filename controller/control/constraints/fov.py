r"""Field-of-view cone: the angle between R2's optical axis and the line from R2's optical centre
to R1's tip stays below θ_safe.

With ``v = t1 − t2`` (tip minus optical centre) and ``l`` the optical axis (−k of R2's effector),
``c = <v, l> / ‖v‖ = cos∠(v, l)`` and the row keeps ``h = c − cos θ_safe ≥ 0`` (dimensionless).
This is the cone's normalised form (not the polynomial ``<v,l>² − cos²θ ‖v‖² ≥ 0``): exact for
the cone, the half-cone in front of the camera is selected by the focus band, and η has the units
of a rate on cos(angle). Jacobian: ``J_c = (lᵀ J_v + vᵀ J_l)/‖v‖ − <v,l> vᵀ J_v / ‖v‖³``.
"""

from __future__ import annotations

import numpy as np

from controller.control.constraints.base import VFIRows, check_gain
from controller.kinematics._task_kernels import cone_cosine
from controller.kinematics.camera import THETA_SAFE_RAD
from controller.kinematics.model import ModelState

__all__ = ["FieldOfViewCone", "cone_cosine"]


class FieldOfViewCone:
    family = "fov"
    n_rows = 1

    def __init__(self, theta_safe: float = THETA_SAFE_RAD, eta: float = 5.0, margin: float = 1e-5):
        if not (0 < theta_safe < np.pi / 2):
            raise ValueError(f"theta_safe must be in (0, π/2) rad, got {theta_safe}")
        if not (0 <= margin < theta_safe):
            raise ValueError(f"margin must be in [0, theta_safe) rad, got {margin}")
        self.theta_safe = float(theta_safe)
        # enforced at θ_safe − margin: a discrete-time VFI sits on its boundary to O(dt²)
        self.cos_safe = float(np.cos(theta_safe - margin))
        self.eta = check_gain(eta)

    def rows(self, model: ModelState, parameters: bool = False) -> VFIRows:
        v, J_vq, J_va, l, J_lq, J_la = model.tip_in_camera(parameters)
        c, J_q = cone_cosine(v, J_vq, l, J_lq)
        J_a = cone_cosine(v, J_va, l, J_la)[1][None] if parameters else None
        return VFIRows(self.family, np.array([c - self.cos_safe]), J_q[None], J_a, np.array([self.eta]))
