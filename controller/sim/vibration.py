"""Camera-mount vibration in simulation: a sinusoidal offset of the *true* camera position.

The paper blames residual image motion on the microscope mount's vibration (5-15 Hz, tenths of a
millimetre). Here the true camera origin moves by ``amplitude · sin(2π f t)`` along a fixed axis of
the camera frame (default its x axis, the image's u direction); its orientation is unchanged. Only
what *looks through* the camera sees it (the oracle tracker and the real-FoV metric); the robots'
kinematics, the collision check and the controller's model do not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["CameraVibration", "VibratedModel", "MAX_AMPLITUDE_M", "MAX_FREQUENCY_HZ"]

MAX_AMPLITUDE_M = 0.005  # 5 mm: ten times the largest mount vibration the study asks about
MAX_FREQUENCY_HZ = 100.0  # below the 250 Hz control rate's Nyquist limit


@dataclass(frozen=True)
class CameraVibration:
    """Sinusoidal camera offset: ``amplitude_m`` [m] (0 = none), ``frequency_hz`` [Hz], ``axis`` (3,) a
    unit direction in the camera frame (default x)."""

    amplitude_m: float = 0.0
    frequency_hz: float = 10.0
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)

    def __post_init__(self):
        if not (math.isfinite(self.amplitude_m) and 0 <= self.amplitude_m <= MAX_AMPLITUDE_M):
            raise ValueError(f"vibration amplitude must be in [0, {MAX_AMPLITUDE_M}] m, got {self.amplitude_m}")
        if not (math.isfinite(self.frequency_hz) and 0 < self.frequency_hz <= MAX_FREQUENCY_HZ):
            raise ValueError(f"vibration frequency must be in (0, {MAX_FREQUENCY_HZ:g}] Hz, got {self.frequency_hz}")
        n = float(np.linalg.norm(self.axis))
        if len(self.axis) != 3 or not abs(n - 1.0) < 1e-9:
            raise ValueError(f"vibration axis must be a unit 3-vector, got {self.axis}")

    @property
    def active(self) -> bool:
        return self.amplitude_m > 0

    def offset(self, t: float, R_cam) -> np.ndarray:
        """World offset (3,) [m] of the camera origin at time ``t`` [s] for camera rotation ``R_cam`` (3, 3)."""
        s = self.amplitude_m * math.sin(2.0 * math.pi * self.frequency_hz * t)
        return s * (np.asarray(R_cam) @ np.asarray(self.axis, dtype=np.float64))


class VibratedModel:
    """A true :class:`~controller.kinematics.model.ModelState` whose camera (branch 1) translation is
    shifted by ``offset`` (3,) [m]; every other attribute is the wrapped model's.

    Only ``translation(1)`` changes: the camera pose as the oracle tracker and the FoV metric read it
    (``rotation_matrix(1)``, ``translation(1)``). ``pose(1)`` (the dual quaternion) is refused rather
    than returned unshifted.
    """

    def __init__(self, model, offset):
        self._model = model
        self.offset = np.asarray(offset, dtype=np.float64)

    def translation(self, i: int) -> np.ndarray:
        t = self._model.translation(i)
        return t + self.offset if i == 1 else t

    def pose(self, i: int) -> np.ndarray:
        if i == 1:
            raise NotImplementedError("the vibrated camera's pose is given by rotation_matrix(1), translation(1)")
        return self._model.pose(i)

    def __getattr__(self, name):
        return getattr(self._model, name)
