r"""Focus band: the distance from R2's optical centre to R1's tip stays within d ± band.

A pair of complementary point-to-point VFIs on the **squared** distance ``D = ‖t1 − t2‖²`` [m²]
(paper; Marinho et al. 2019 constraints (17), (18)): a forbidden zone ``D ≥ (d − band)²`` and a
safe zone ``D ≤ (d + band)²``.
"""

from __future__ import annotations

import numpy as np

from controller.control.constraints.base import VFIRows, check_gain
from controller.kinematics._task_kernels import focus_rows
from controller.kinematics.camera import FOCUS_BAND_M, FOCUS_DISTANCE_M
from controller.kinematics.model import ModelState

__all__ = ["FocusBand"]


class FocusBand:
    family = "focus"
    n_rows = 2

    def __init__(self, distance: float = FOCUS_DISTANCE_M, band: float = FOCUS_BAND_M, eta: float = 2.0,
                 margin: float = 1e-5):
        if not (distance > 0 and 0 < band < distance):
            raise ValueError(f"need distance > band > 0 [m], got distance={distance}, band={band}")
        if not (0 <= margin < band):
            raise ValueError(f"margin must be in [0, band) m, got {margin}")
        self.distance, self.band = float(distance), float(band)
        # enforced with a margin [m] inside the band (discrete-time slack of the VFI)
        self.D_min = (distance - band + margin) ** 2
        self.D_max = (distance + band - margin) ** 2
        self.eta = check_gain(eta)
        self._eta = np.full(2, self.eta)

    def rows(self, model: ModelState, parameters: bool = False) -> VFIRows:
        v, J_vq, J_va, *_ = model.tip_in_camera(parameters)
        h, J_q = focus_rows(v, J_vq, self.D_min, self.D_max)
        J_a = focus_rows(v, J_va, self.D_min, self.D_max)[1] if parameters else None
        return VFIRows(self.family, h, J_q, J_a, self._eta)
