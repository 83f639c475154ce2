"""The adaptation law's gains and gates (:class:`AdaptationGains`), and how far an estimate is from the
truth, per kind of parameter (:func:`parameter_error_by_kind`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.kinematics.platform import parameter_kinds

__all__ = ["AdaptationGains", "parameter_error_by_kind"]


@dataclass(frozen=True)
class AdaptationGains:
    """η_a = 7 [1/s] (paper); Λ_a = λ_a / σ_k per parameter (σ_k = the profile's half-width, so
    parameters expected to be wrong by more are cheaper to move); bounds = nominal ± scale·σ;
    f = share of the VFI budget given to parameter motion; gating of measurements."""

    eta_a: float = 7.0
    damping: float = 1e-5
    bounds_scale: float = 2.0
    vfi_fraction: float = 0.1
    max_error_rad: float = np.deg2rad(5.0)  # outlier gate on ‖ỹ‖
    min_confidence: float = 0.5
    max_age_s: float = 0.15  # stale measurements make no update
    period_s: float = 1.0 / 32.0  # T: integration step of â
    param_space_families: tuple = ("stage", "robots")

    def __post_init__(self):
        for name in ("eta_a", "damping", "bounds_scale", "max_error_rad", "max_age_s", "period_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.vfi_fraction <= 1:
            raise ValueError(f"vfi_fraction must be in [0, 1], got {self.vfi_fraction}")


def parameter_error_by_kind(a_hat, a_true) -> dict[str, float]:
    """Norm of â − a_true per kind (``platform.PARAMETER_KINDS``): camera extrinsics (R2 effector),
    drill-tip offset (R1 effector), DH lengths, DH angles, base; lengths in mm, angles in degrees."""
    e = np.asarray(a_hat) - np.asarray(a_true)
    k = np.concatenate([parameter_kinds(), parameter_kinds()])
    is_r2 = np.arange(88) >= 44
    out = {}
    for label, mask, unit in (
        ("camera_translation_mm", is_r2 & (k == 4), 1e3),
        ("camera_rotation_deg", is_r2 & (k == 5), np.rad2deg(1.0)),
        ("drill_translation_mm", ~is_r2 & (k == 4), 1e3),
        ("drill_rotation_deg", ~is_r2 & (k == 5), np.rad2deg(1.0)),
        ("dh_length_mm", k == 2, 1e3),
        ("dh_angle_deg", k == 3, np.rad2deg(1.0)),
        ("base_translation_mm", k == 0, 1e3),
        ("base_rotation_deg", k == 1, np.rad2deg(1.0)),
    ):
        out[label] = float(np.linalg.norm(e[mask]) * unit)
    return out
