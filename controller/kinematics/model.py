r"""One evaluation of both branches at ``(q, a)``: poses, points and their Jacobians.

Everything a tick needs from the kinematic model is computed once here and shared by the task
cost, every constraint family and the adaptation: R1's drill tip, R2's optical frame, collision
points, and (when ``parameters=True``) the same quantities' Jacobians in parameter space.

Column layout: joint Jacobians have 16 columns ``[q1 (8); q2 (8)]``; parameter Jacobians have
88 columns ``[a1 (44); a2 (44)]``.
"""

from __future__ import annotations

import numpy as np

from controller.kinematics._kernels import collision_rows, points_kernel
from controller.kinematics._task_kernels import twist_direction_jacobian, twist_point_jacobian
from controller.kinematics.chain import ChainKinematics
from controller.kinematics.platform import Platform

__all__ = ["ModelState", "evaluate_model", "EFFECTOR"]

EFFECTOR = -1  # frame index meaning "the effector frame" in point specs

class ModelState:
    """Kinematics of both branches at one (q, a).

    Attributes:
        q: (16,) joint positions; a: (88,) parameters.
        kin: (ChainKinematics of R1, of R2).
        parameters: whether parameter Jacobians are available.
    """

    def __init__(self, platform: Platform, q: np.ndarray, a: np.ndarray, kin: tuple, parameters: bool):
        self.platform = platform
        self.q = q
        self.a = a
        self.kin: tuple[ChainKinematics, ChainKinematics] = kin
        self.parameters = parameters
        self._tw_q = (kin[0].joint_twists, kin[1].joint_twists)

    # -- poses --------------------------------------------------------------------------------
    def pose(self, i: int) -> np.ndarray:
        """Effector pose (8,) of branch i (0 = R1 drill tip, 1 = R2 camera)."""
        return self.kin[i].x

    def translation(self, i: int) -> np.ndarray:
        """Effector translation (3,) [m] of branch i."""
        return self.kin[i].t

    def rotation_matrix(self, i: int) -> np.ndarray:
        return self.kin[i].R_x

    def optical_axis(self) -> np.ndarray:
        """World direction (3,) of R2's optical axis (−k of the camera frame, :mod:`.axes`)."""
        return -self.kin[1].R_x[:, 2]

    def drill_axis(self) -> np.ndarray:
        """World direction (3,) of R1's drill axis (+k of the tip frame, chuck → tip, :mod:`.axes`)."""
        return self.kin[0].R_x[:, 2]

    # -- points and directions with Jacobians ------------------------------------------------
    def points(self, i: int, frames, offsets, parameters: bool = False):
        """Points rigidly attached to branch i, in one batch.

        Args:
            frames: (m,) frame indices 0..7 (frame k moves with joints ≤ k) or EFFECTOR (−1).
            offsets: (m, 3) offsets in those frames [m].
            parameters: also return parameter Jacobians.
        Returns:
            (P (m, 3), J_q (m, 3, 16), J_a (m, 3, 88) or None), zero outside branch i's columns.
        """
        k = self.kin[i]
        frames = np.asarray(frames, dtype=np.int64)
        offsets = np.asarray(offsets, dtype=np.float64)
        P, J_q = points_kernel(k.frames_R, k.frames_p, k.t, k.R_x, self._tw_q[i], frames, offsets, 8 * i, 16, True)
        J_a = None
        if parameters:
            self._need_parameters()
            _, J_a = points_kernel(k.frames_R, k.frames_p, k.t, k.R_x, k.twists, frames, offsets, 44 * i, 88, False)
        return P, J_q, J_a

    def collision_rows(self, spec, parameters: bool = False):
        """Stage and robot-robot rows in one compiled pass; ``spec`` from a collision family.

        Returns (h (m,), J_q (m, 16), J_a (m, 88) or None).
        """
        if parameters:
            self._need_parameters()
        k1, k2 = self.kin
        tw_a = (k1.twists, k2.twists)
        h, J_q, J_a = collision_rows(*spec, (k1.frames_R, k2.frames_R), (k1.frames_p, k2.frames_p), (k1.t, k2.t),
                                     (k1.R_x, k2.R_x), self._tw_q, tw_a, parameters)
        return h, J_q, J_a if parameters else None

    def point(self, i: int, frame: int | None, offset, parameters: bool = False):
        """One point: (p (3,), J_q (3, 16), J_a (3, 88) or None); ``frame=None`` is the effector."""
        P, J_q, J_a = self.points(i, [EFFECTOR if frame is None else frame], [offset], parameters)
        return P[0], J_q[0], None if J_a is None else J_a[0]

    def effector_point(self, i: int, parameters: bool = False):
        """Effector origin of branch i with Jacobians (cached): (t (3,), J_q (3, 16), J_a | None)."""
        key = ("eff", i, parameters)
        if key not in self.__dict__:
            k = self.kin[i]
            J_a = None
            if parameters:
                self._need_parameters()
                J_a = twist_point_jacobian(k.twists, k.t, 44 * i, 88)
            self.__dict__[key] = (k.t, twist_point_jacobian(self._tw_q[i], k.t, 8 * i, 16), J_a)
        return self.__dict__[key]

    def axis(self, parameters: bool = False):
        """R2's optical axis with Jacobians: (l (3,), J_q (3, 16), J_a (3, 88) or None); l̇ = ω × l."""
        l = self.optical_axis()
        J_a = None
        if parameters:
            self._need_parameters()
            J_a = twist_direction_jacobian(self.kin[1].twists, l, 44, 88)
        return l, twist_direction_jacobian(self._tw_q[1], l, 8, 16), J_a

    def _need_parameters(self) -> None:
        if not self.parameters:
            raise ValueError("parameter Jacobians need evaluate_model(..., parameters=True)")

    def tip_in_camera(self, parameters: bool = False):
        """v = tip − optical centre (3,) [m] and l with their Jacobians, for FoV and focus rows.

        Returns (v, J_v_q (3, 16), J_v_a (3, 88) | None, l, J_l_q, J_l_a | None); cached per call kind.
        """
        key = ("tic", parameters)
        if key not in self.__dict__:
            t1, Jq1, Ja1 = self.effector_point(0, parameters)
            t2, Jq2, Ja2 = self.effector_point(1, parameters)
            l, Jql, Jal = self.axis(parameters)
            J_v_a = None if Ja1 is None else Ja1 - Ja2
            self.__dict__[key] = (t1 - t2, Jq1 - Jq2, J_v_a, l, Jql, Jal)
        return self.__dict__[key]


def evaluate_model(platform: Platform, q, a, parameters: bool = False) -> ModelState:
    """Evaluate both branches at ``q`` (16,) and ``a`` (88,)."""
    q = np.asarray(q, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    if q.shape != (16,):
        raise ValueError(f"q must have shape (16,), got {q.shape}")
    if a.shape != (88,):
        raise ValueError(f"a must have shape (88,), got {a.shape}")
    if not np.isfinite(q.sum() + a.sum()):  # a NaN or inf anywhere makes the sum non-finite
        raise ValueError("q and a must be finite")
    kin = (
        platform.r1.chain.evaluate(q[:8], a[:44], parameters=parameters),
        platform.r2.chain.evaluate(q[8:], a[44:], parameters=parameters),
    )
    return ModelState(platform, q, a, kin, parameters)
