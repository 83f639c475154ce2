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

from controller.constraints.base import VFIRows, check_gain
from controller.model import EFFECTOR, ModelState
from controller.platform import Platform

__all__ = ["StageCollision"]


class StageCollision:
    family = "stage"

    def __init__(self, platform: Platform, eta: float = 2.0, plane_margin: float = 0.005,
                 line_margin: float = 0.05, tip_plane_margin: float = 0.005):
        self.eta = check_gain(eta)
        self.top_z = platform.stage_top_z
        self.r_safe_sq = (platform.stage_radius + line_margin) ** 2
        self.branch_points = []  # per branch: (frames (m,), offsets (m, 3))
        kinds, margins, point_rows = [], [], []
        base = 0
        for b in platform.branches:
            frames = [EFFECTOR if f is None else f for f, _, _ in b.points]
            self.branch_points.append((np.array(frames), np.array([o for _, o, _ in b.points], float)))
            for j, (f, _, checks) in enumerate(b.points):
                for kind in checks:
                    kinds.append(kind == "plane")
                    margins.append(tip_plane_margin if f is None else plane_margin)
                    point_rows.append(base + j)
            base += len(b.points)
        self._plane = np.array(kinds)
        self._margin = np.array(margins)
        self._point = np.array(point_rows)
        self.n_rows = len(point_rows)
        self._eta = np.full(self.n_rows, self.eta)

    def rows(self, model: ModelState, parameters: bool = False) -> VFIRows:
        batches = [model.points(i, f, o, parameters) for i, (f, o) in enumerate(self.branch_points)]
        P = np.concatenate([b[0] for b in batches])[self._point]
        J_q = np.concatenate([b[1] for b in batches])[self._point]
        plane = self._plane
        # plane: signed distance above z = top (normal +z); line: squared distance to the z axis
        h = np.where(plane, P[:, 2] - self.top_z - self._margin, P[:, 0] ** 2 + P[:, 1] ** 2 - self.r_safe_sq)
        line_J = lambda J: 2 * (P[:, 0, None] * J[:, 0] + P[:, 1, None] * J[:, 1])  # noqa: E731
        Jh_q = np.where(plane[:, None], J_q[:, 2], line_J(J_q))
        Jh_a = None
        if parameters:
            J_a = np.concatenate([b[2] for b in batches])[self._point]
            Jh_a = np.where(plane[:, None], J_a[:, 2], line_J(J_a))
        return VFIRows(self.family, h, Jh_q, Jh_a, self._eta)
