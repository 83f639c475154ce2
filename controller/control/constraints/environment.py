r"""Collisions of both robots with the central work stage: a cylinder limited by its top plane.

Each robot has 4 points (``Branch.points``). Points that work above the stage (shoulder, flange,
tool) keep a signed distance of at least ``plane_margin`` above the stage's top plane
(point-to-plane, signed, m). Points that move beside the stage, below its top (the COBOTTA base
on the carriage, the shoulder) keep a **squared** distance of at least
``(stage_radius + line_margin)²`` from the cylinder's axis (point-to-line, m²). A cylinder limited
by a plane is a union of two half-spaces, which one QP row cannot express; choosing the check per
point keeps every row a sound VFI.
"""

from __future__ import annotations

import numpy as np

from controller.control.constraints.base import VFIRows, check_gain
from controller.kinematics.model import EFFECTOR, ModelState
from controller.kinematics.platform import Platform

__all__ = ["StageCollision"]


class StageCollision:
    family = "stage"

    def __init__(self, platform: Platform, eta: float = 2.0, plane_margin: float = 0.005,
                 line_margin: float = 0.05, tip_plane_margin: float = 0.005):
        self.eta = check_gain(eta)
        self.top_z = platform.stage_top_z
        self.r_safe_sq = (platform.stage_radius + line_margin) ** 2
        kind, branch, frame, offset, const = [], [], [], [], []
        for i, b in enumerate(platform.branches):
            for f, o, checks in b.points:
                for check in checks:
                    plane = check == "plane"
                    margin = tip_plane_margin if f is None else plane_margin
                    kind.append(0 if plane else 1)
                    branch.append(i)
                    frame.append(EFFECTOR if f is None else f)
                    offset.append(o)
                    const.append(self.top_z + margin if plane else self.r_safe_sq)
        m = len(kind)
        # (kind, branch, frame, offset, frame_b, offset_b, const) for the compiled row kernel
        self.spec = (np.array(kind, np.int64), np.array(branch, np.int64), np.array(frame, np.int64),
                     np.array(offset, float).reshape(m, 3), np.zeros(m, np.int64), np.zeros((m, 3)),
                     np.array(const, float))
        self.n_rows = m
        self._eta = np.full(m, self.eta)

    def rows(self, model: ModelState, parameters: bool = False) -> VFIRows:
        h, J_q, J_a = model.collision_rows(self.spec, parameters)
        return VFIRows(self.family, h, J_q, J_a, self._eta)
