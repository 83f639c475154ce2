"""Joint position limits as VFIs (both branches); velocity limits are the QP's box bounds."""

from __future__ import annotations

import numpy as np

from controller.control.constraints.base import VFIRows, check_gain
from controller.kinematics.model import ModelState
from controller.kinematics.platform import Platform


class JointPositionLimits:
    """``q − q_min ≥ margin`` and ``q_max − q ≥ margin`` for all 16 joints (rad or m).

    Joint positions do not depend on the kinematic parameters, so J_a = 0.
    """

    family = "joint_limits"

    def __init__(self, platform: Platform, eta: float = 1.0, margin: float = 0.0):
        self.q_min = platform.q_min + margin
        self.q_max = platform.q_max - margin
        self.eta = check_gain(eta)
        self.n_rows = 32
        eye = np.eye(16)
        self._J_q = np.vstack([eye, -eye])
        self._J_a = np.zeros((32, 88))
        self._eta = np.full(32, self.eta)

    def rows(self, model: ModelState, parameters: bool = False) -> VFIRows:
        q = model.q
        h = np.concatenate([q - self.q_min, self.q_max - q])
        return VFIRows(self.family, h, self._J_q, self._J_a if parameters else None, self._eta)


class JointVelocityLimits:
    """Symmetric joint velocity limits |q̇| ≤ q̇_max (rad/s, m/s), passed to the QP as box bounds."""

    def __init__(self, platform: Platform, scale: float = 1.0):
        if not (0 < scale <= 1):
            raise ValueError(f"scale must be in (0, 1], got {scale}")
        self.q_dot_max = platform.q_dot_max * scale

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return -self.q_dot_max, self.q_dot_max
