r"""Collisions between the robots: point-to-point **squared** distances ≥ d_safe² (m²)."""

from __future__ import annotations

import numpy as np

from controller.control.constraints.base import VFIRows, check_gain
from controller.kinematics.model import EFFECTOR, ModelState

__all__ = ["RobotCollision", "DEFAULT_PAIRS"]

# (R1 frame, R1 offset, R2 frame, R2 offset, safe distance [m]); frames: 5 forearm, 7 flange,
# None effector (R1: drill tip; R2: optical centre). Points sit around effectors and links.
DEFAULT_PAIRS = (
    (7, (0, 0, 0), 7, (0, 0, 0), 0.12),          # flange – flange
    (None, (0, 0, -0.05), 7, (0, 0, 0), 0.10),   # drill body – camera flange
    (7, (0, 0, 0), None, (0, 0, 0), 0.10),       # drill flange – lens
    (5, (0, 0, 0), 5, (0, 0, 0), 0.15),          # forearm – forearm
    (None, (0, 0, 0), None, (0, 0, 0.0), 0.20),  # drill tip – lens (never closer than 0.2 m)
)


class RobotCollision:
    family = "robots"

    def __init__(self, pairs=DEFAULT_PAIRS, eta: float = 2.0):
        self.eta = check_gain(eta)
        m = len(pairs)
        f1 = [EFFECTOR if p[0] is None else p[0] for p in pairs]
        f2 = [EFFECTOR if p[2] is None else p[2] for p in pairs]
        # (kind 2 = R1 point a vs R2 point b, branch, frame_a, offset_a, frame_b, offset_b, d_safe²)
        self.spec = (np.full(m, 2, np.int64), np.zeros(m, np.int64), np.array(f1, np.int64),
                     np.array([p[1] for p in pairs], float).reshape(m, 3), np.array(f2, np.int64),
                     np.array([p[3] for p in pairs], float).reshape(m, 3),
                     np.array([p[4] for p in pairs], float) ** 2)
        self.n_rows = m
        self._eta = np.full(m, self.eta)

    def rows(self, model: ModelState, parameters: bool = False) -> VFIRows:
        h, J_q, J_a = model.collision_rows(self.spec, parameters)
        return VFIRows(self.family, h, J_q, J_a, self._eta)
