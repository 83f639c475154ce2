"""The platform's two axes, one home: R1's drill axis and R2's optical axis, in their frames and in the world.

- R1's tip frame: **+k** points along the drill bit, from the chuck to the tip (the renderer, the
  shaft keypoint, the drill teleop and its tilt limit all use this).
- R2's camera frame: the optical axis is **−k** (the paper's convention; the pinhole looks along −k).
"""

from __future__ import annotations

import numpy as np

from controller.kinematics import dq

__all__ = ["DRILL_AXIS", "OPTICAL_AXIS", "drill_axis"]

DRILL_AXIS = np.array([0.0, 0.0, 1.0])  # tip frame: the drill axis is +k, chuck -> tip
OPTICAL_AXIS = np.array([0.0, 0.0, -1.0])  # camera frame: the optical axis is −k


def drill_axis(r) -> np.ndarray:
    """The drill axis (3,) (unit, world) of the drill's rotation ``r`` (4,) (unit quaternion): the tip frame's +k."""
    return dq.rotation_matrix(np.asarray(r, dtype=float))[:, 2]
