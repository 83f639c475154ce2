r"""Intrinsics adaptation: the camera's focal length and principal point estimated beside the 88
kinematic parameters (the paper's future work; derivation in ``docs/calibration.md``, "Intrinsics adaptation").

The estimate is ``ĉ = (ŝ, ĉx, ĉy)``: one focal scale (``f̂x = ŝ fx``, ``f̂y = ŝ fy`` of the configured
camera ``K``, so the pixel aspect ratio stays calibrated) and the principal point [px, image column
and row]. The tracker's centre-adjusted pixel ``(u, v)`` is relative to ``K``'s principal point, so the
image pixel is ``(u + cx, v + cy)`` whatever ĉ is. The measured line (paper eq. measured_line, with the
lens removed as :func:`controller.kinematics.camera.pixel_to_line` does) is then

    x_d = (col − ĉx) / f̂x,  y_d = (row − ĉy) / f̂y        distorted normalised coordinates
    (x, y) = U(x_d, y_d)                                  undistortion (identity without a lens)
    y(ĉ) = (x i + y j − k) / ‖x i + y j − k‖

and its Jacobian ``∂y/∂ĉ`` (4, 3) is the chain ``N'(p) · J_D(x, y)⁻¹ · ∂(x_d, y_d)/∂ĉ`` with
``N'(p) = (I − y yᵀ) / ‖p‖``, ``J_D`` the lens Jacobian at the undistorted point and
``∂x_d/∂ŝ = −x_d/ŝ``, ``∂x_d/∂ĉx = −1/f̂x``, ``∂y_d/∂ŝ = −y_d/ŝ``, ``∂y_d/∂ĉy = −1/f̂y``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from controller.kinematics import camera
from controller.kinematics.distortion import distort_normalised_jacobian

__all__ = ["IntrinsicsBounds", "IntrinsicsEstimate", "estimated_intrinsics", "measured_line",
           "measured_line_jacobian"]


@dataclass(frozen=True)
class IntrinsicsBounds:
    """Where the estimate may go: fx, fy within ``nominal × (1 ± focal_fraction)``, cx, cy within
    ``nominal ± principal_point_px`` [px]. The damping's σ is half of each bound, as for the kinematic
    parameters (bounds = nominal ± 2σ)."""

    focal_fraction: float = 0.10
    principal_point_px: float = 50.0

    def __post_init__(self):
        if not 0 < self.focal_fraction < 1:
            raise ValueError(f"focal_fraction must be in (0, 1), got {self.focal_fraction}")
        if not self.principal_point_px > 0:
            raise ValueError(f"principal_point_px must be > 0, got {self.principal_point_px}")


def estimated_intrinsics(K: camera.Intrinsics, c) -> camera.Intrinsics:
    """``K`` with ``c = (s, cx, cy)``: fx, fy × s and the principal point ``(cx, cy)`` [px] (lens kept)."""
    s, cx, cy = (float(x) for x in c)
    return replace(K, fx=K.fx * s, fy=K.fy * s, cx=cx, cy=cy)


def measured_line(u: float, v: float, K: camera.Intrinsics, c) -> np.ndarray:
    """The measured line (4,) of the centre-adjusted pixel ``(u, v)`` [px] (relative to ``K``'s principal
    point) through the estimated camera ``estimated_intrinsics(K, c)``."""
    Kc = estimated_intrinsics(K, c)
    col, row = camera.to_image(u, v, K)
    return camera.pixel_to_line(*camera.from_image(col, row, Kc), Kc)


def measured_line_jacobian(u: float, v: float, K: camera.Intrinsics, c) -> np.ndarray:
    """``∂y/∂c`` (4, 3) of :func:`measured_line` w.r.t. ``c = (s, cx, cy)`` [1, px, px]."""
    Kc = estimated_intrinsics(K, c)
    col, row = camera.to_image(u, v, K)
    xd, yd = (col - Kc.cx) / Kc.fx, (row - Kc.cy) / Kc.fy
    uu, vu = camera.undistort_uv(*camera.from_image(col, row, Kc), Kc)
    x, y = uu / Kc.fx, vu / Kc.fy
    d_dist = np.array([[-xd / c[0], -1.0 / Kc.fx, 0.0],
                       [-yd / c[0], 0.0, -1.0 / Kc.fy]])  # ∂(x_d, y_d)/∂c
    d_und = d_dist if not Kc.distorted else np.linalg.solve(distort_normalised_jacobian(x, y, Kc.distortion), d_dist)
    p = np.array([x, y, -1.0])
    n = np.linalg.norm(p)
    line = p / n
    d_line = (np.eye(3) - np.outer(line, line))[:, :2] / n  # ∂(p/‖p‖)/∂(x, y)
    J = np.zeros((4, 3))
    J[1:] = d_line @ d_und
    return J


class IntrinsicsEstimate:
    """The estimate ĉ (3,), its bounds and damping σ, for :class:`~controller.control.adaptive.AdaptiveController`.

    The adaptation QP's variables for ĉ are ``w = ċ / units``, ``units = (1 / t, fx, fy)`` with ``t`` the
    real FoV's half-height in normalised coordinates (``tan θ_safe`` for the paper's camera): a focal
    change as the shift it makes at the FoV's edge, the principal point in normalised coordinates. Both
    are then angles, like the camera's rotation parameters; in [1, px] their Jacobian columns are
    ~1e-2 and ~1e-5 and the QP's absolute tolerance (1e-6) would not resolve them. The cost is the same.

    Args:
        K: the configured camera (the tracker's centre-adjusted pixels are relative to its principal
            point); the estimate starts at it: ``ĉ = (1, cx, cy)``.
        bounds: :class:`IntrinsicsBounds`.
    """

    n = 3

    def __init__(self, K: camera.Intrinsics, bounds: IntrinsicsBounds = IntrinsicsBounds()):
        self.K, self.bounds = K, bounds
        self.c_nominal = np.array([1.0, K.cx, K.cy])
        half = np.array([bounds.focal_fraction, bounds.principal_point_px, bounds.principal_point_px])
        self.c_min, self.c_max = self.c_nominal - half, self.c_nominal + half
        self.sigma = half / 2
        self.units = np.array([2 * K.fy / K.fov_height, K.fx, K.fy])
        self.c_hat = self.c_nominal.copy()

    @property
    def sigma_w(self) -> np.ndarray:
        """The damping's σ (3,) in the QP's units (``w = ċ / units``)."""
        return self.sigma / self.units

    @property
    def intrinsics(self) -> camera.Intrinsics:
        """The estimated camera: ``K`` with f̂x, f̂y, ĉx, ĉy."""
        return estimated_intrinsics(self.K, self.c_hat)

    def line(self, u: float, v: float) -> tuple[np.ndarray, np.ndarray]:
        """The measured line (4,) of pixel ``(u, v)`` through the estimate and its Jacobian w.r.t. the QP's
        variables, ``∂y/∂ĉ · diag(units)`` (4, 3)."""
        return (measured_line(u, v, self.K, self.c_hat),
                measured_line_jacobian(u, v, self.K, self.c_hat) * self.units)

    @staticmethod
    def tangent(y_hat, J, y_err) -> tuple[np.ndarray, np.ndarray]:
        """``P J`` and ``P ỹ`` with ``P = I − ŷ ŷᵀ``: the error's component along ŷ, ``1 − cos ∠(ŷ, y)``,
        is second order and no ȧ reaches it (``ŷᵀ J_ŷ,â = 0``), but ∂y/∂ĉ does, at first order in the
        angle: left in, the fit spends large ċ on it. Without ĉ the projection changes no ȧ."""
        P = np.eye(4) - np.outer(y_hat, y_hat)
        return P @ J, P @ y_err

    def box(self, T: float) -> tuple[np.ndarray, np.ndarray]:
        """Bounds (3,) each on w so that ``ĉ + T units w`` stays within the bounds (0 always inside)."""
        lo, hi = (self.c_min - self.c_hat) / (T * self.units), (self.c_max - self.c_hat) / (T * self.units)
        return np.minimum(lo, 0), np.maximum(hi, 0)

    def step(self, w, T: float) -> None:
        """``ĉ ← ĉ + T units w``, clipped to the bounds."""
        self.c_hat = np.clip(self.c_hat + T * self.units * np.asarray(w), self.c_min, self.c_max)

    def reset(self) -> None:
        self.c_hat = self.c_nominal.copy()

    def report(self, true: camera.Intrinsics | None = None) -> dict:
        """Start and current fx, fy, cx, cy [px] and focal scale; with ``true``, the true camera's too."""
        K, Kc = self.K, self.intrinsics
        out = {"start": {"focal_scale": 1.0, "fx": K.fx, "fy": K.fy, "cx": K.cx, "cy": K.cy},
               "end": {"focal_scale": float(self.c_hat[0]), "fx": Kc.fx, "fy": Kc.fy, "cx": Kc.cx, "cy": Kc.cy},
               "bounds": {"focal_fraction": self.bounds.focal_fraction,
                          "principal_point_px": self.bounds.principal_point_px}}
        if true is not None:
            out["true"] = {"focal_scale": true.fx / K.fx, "fx": true.fx, "fy": true.fy, "cx": true.cx, "cy": true.cy}
        return out
