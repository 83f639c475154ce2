"""Simulator of the platform: integrates joint velocities on the *true* parameters.

The controller never reads ``a_true``: it sees joint positions (``q``) and camera measurements
(the projection of the true tip through the true camera, optionally with noise, latency and
dropouts added by the measurement pipeline).
"""

from __future__ import annotations

import numpy as np

from controller.kinematics import camera
from controller.kinematics.model import ModelState, evaluate_model
from controller.kinematics.platform import Platform
from controller.sim.vibration import CameraVibration, VibratedModel

__all__ = ["SimPlatform"]


class SimPlatform:
    """The true robots. ``q`` (16,) integrates commanded velocities, clipped to the true limits.

    Args:
        platform: geometry and limits.
        a_true: (88,) true parameters.
        q0: (16,) initial joint positions.
        intrinsics: true camera intrinsics.
        vibration: the camera mount's vibration (:meth:`viewed_model`); default none.
    """

    def __init__(self, platform: Platform, a_true, q0, intrinsics: camera.Intrinsics = camera.DEFAULT_INTRINSICS,
                 vibration: CameraVibration | None = None):
        self.platform = platform
        self.a_true = np.asarray(a_true, dtype=np.float64).copy()
        self.q = np.asarray(q0, dtype=np.float64).copy()
        if self.a_true.shape != (88,) or self.q.shape != (16,):
            raise ValueError(f"a_true must be (88,) and q0 (16,), got {self.a_true.shape}, {self.q.shape}")
        self.K = intrinsics
        self.vibration = CameraVibration() if vibration is None else vibration
        self.t = 0.0
        self._q_dot_max = platform.q_dot_max
        self._true_cache: tuple[float, ModelState] | None = None

    def step(self, q_dot, dt: float) -> None:
        """Advance ``dt`` [s] with joint velocities ``q_dot`` (16,); non-finite input stops the robot."""
        q_dot = np.asarray(q_dot, dtype=np.float64)
        if q_dot.shape != (16,) or not np.isfinite(q_dot.sum()):
            q_dot = np.zeros(16)
        v_max = self._q_dot_max
        q = self.q + np.minimum(np.maximum(q_dot, -v_max), v_max) * dt
        self.q = np.minimum(np.maximum(q, self.platform.q_min), self.platform.q_max)
        self.t += dt
        self._true_cache = None

    def true_model(self) -> ModelState:
        """True kinematics at the current q (cached until the next step)."""
        if self._true_cache is None:
            self._true_cache = (self.t, evaluate_model(self.platform, self.q, self.a_true))
        return self._true_cache[1]

    def viewed_model(self, t: float | None = None):
        """The true model as the camera sees it at time ``t`` [s] (default the sim's own clock): the true
        kinematics with the camera shifted by the mount's vibration (:class:`VibratedModel`); without
        vibration the true model itself. The tracker and the FoV metric use this, nothing else."""
        model = self.true_model()
        if not self.vibration.active:
            return model
        t = self.t if t is None else t
        return VibratedModel(model, self.vibration.offset(t, model.rotation_matrix(1)))
