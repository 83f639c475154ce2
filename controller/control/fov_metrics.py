"""Run metrics of the paper's Table II: one definition, used everywhere.

- duration ratio: fraction of ticks at which the true tip projects inside the real FoV rectangle
  of the true camera;
- max deviation: max over the run of (true angle between the true optical axis and the true
  camera→tip line) − θ_safe [deg]; negative when the tip never left the cone;
- estimated FoV kept: fraction of ticks at which the estimated model satisfies the FoV cone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller.kinematics import camera
from controller.kinematics.camera import THETA_SAFE_DEG

__all__ = ["ANGLE_TOL_RAD", "DIST_TOL_M", "THETA_SAFE_DEG", "RowMetrics", "RunMetrics"]

# A VFI holds its boundary to solver precision (the cone row is active whenever R2 is dragged by
# the tip); "kept" allows that numerical slack: 1e-6 rad (0.00006°) and 1 µm.
ANGLE_TOL_RAD = 1e-6
DIST_TOL_M = 1e-6


class RunMetrics:
    """Accumulates per-tick values; ``summary()`` gives the JSON fields of ``fovcam experiment``."""

    def __init__(self, theta_safe: float = camera.THETA_SAFE_RAD, focus=(camera.FOCUS_DISTANCE_M, camera.FOCUS_BAND_M),
                 intrinsics: camera.Intrinsics = camera.DEFAULT_INTRINSICS, keep_series: bool = True):
        self.theta_safe = theta_safe
        self.focus = focus
        self.K = intrinsics
        self.keep_series = keep_series
        self.ticks = 0
        self.in_fov = 0
        self.est_kept = 0
        self.focus_kept = 0
        self.max_angle = -np.inf
        self.qp_failures = 0
        self.collisions = 0
        self.margins: dict[str, float] = {}
        self.cycle_s: list[float] = []
        self.series: dict[str, list] = {k: [] for k in ("t", "u", "v", "angle_deg", "est_angle_deg", "focus_m")}

    def add(self, t: float, true_model, est_model, qp_status: str, minima, true_collision_h, cycle_s: float) -> None:
        """One tick: ``minima`` the controller's smallest VFI value per family, ``[(family, min h)]``
        (``TaskController.last_minima``: the margins), ``true_collision_h`` (m,) the true model's collision
        values (a collision when any is < 0), ``cycle_s`` the controller's time [s]."""
        self.add_controller(t, est_model, qp_status, minima, cycle_s)
        p_c = camera.camera_point(true_model.rotation_matrix(1), true_model.translation(1), true_model.translation(0))
        self.add_truth(camera.project_camera(p_c, self.K), camera.angle_of(p_c), math.sqrt(float(p_c @ p_c)),
                       bool(true_collision_h.min() < 0))

    def add_controller(self, t: float, est_model, qp_status: str, minima, cycle_s: float) -> None:
        """What of a tick :meth:`add` takes from the controller (its model, QP status, margins, time)."""
        self.ticks += 1
        est_ang = camera.angle_of(camera.camera_point(est_model.rotation_matrix(1), est_model.translation(1),
                                                      est_model.translation(0)))
        self.est_kept += est_ang <= self.theta_safe + ANGLE_TOL_RAD
        self.qp_failures += qp_status != "solved"
        self.last_est_angle_deg = math.degrees(est_ang)
        margins = self.margins
        for family, m in minima:
            if m < margins.get(family, math.inf):
                margins[family] = m
        self.cycle_s.append(cycle_s)
        if self.keep_series:
            self.series["t"].append(t)
            self.series["est_angle_deg"].append(self.last_est_angle_deg)

    def add_truth(self, uv, ang: float, dist: float, collision: bool) -> None:
        """What of a tick :meth:`add` takes from the truth: the tip's pixel ``uv`` [px] (None behind the
        camera), its angle from the optical axis [rad] and distance [m] in the true camera, a collision."""
        in_fov = camera.in_real_fov(uv, self.K)
        self.in_fov += in_fov
        self.focus_kept += abs(dist - self.focus[0]) <= self.focus[1] + DIST_TOL_M
        self.max_angle = max(self.max_angle, ang)
        self.collisions += collision
        self.last_in_fov, self.last_collision, self.last_angle_deg = in_fov, collision, math.degrees(ang)
        if self.keep_series:
            s = self.series
            s["u"].append(np.nan if uv is None else uv[0])
            s["v"].append(np.nan if uv is None else uv[1])
            s["angle_deg"].append(self.last_angle_deg)
            s["focus_m"].append(dist)

    def add_truths(self, u, v, ang, dist, collision) -> None:
        """:meth:`add_truth` for a run's ticks at once, in order: arrays (ticks,) of the pixel [px] (NaN
        behind the camera), angle [rad], distance [m] and collision flags (``experiment._truth_kernels``)."""
        for k in range(len(ang)):
            uv = None if math.isnan(u[k]) else (float(u[k]), float(v[k]))
            self.add_truth(uv, float(ang[k]), float(dist[k]), bool(collision[k]))

    def summary(self) -> dict:
        n = max(self.ticks, 1)
        cyc = np.asarray(self.cycle_s) * 1e3 if self.cycle_s else np.zeros(1)
        return {
            "duration_ratio": self.in_fov / n,
            "max_deviation_deg": float(np.rad2deg(self.max_angle - self.theta_safe)),
            "estimated_fov_kept": self.est_kept / n,
            "focus_kept": self.focus_kept / n,
            "min_constraint_margin": {k: float(v) for k, v in self.margins.items()},
            "collisions": int(self.collisions),
            "qp_failures": int(self.qp_failures),
            "cycle_ms": {"median": float(np.median(cyc)), "p99": float(np.percentile(cyc, 99))},
        }


@dataclass
class RowMetrics:
    """The same metrics from recorded ``/fov_metrics`` rows (the controller process and ``fovcam runs``):
    the in-FoV flag, angles [deg] and counters the loop publishes, where :class:`RunMetrics` has the models;
    ``theta_safe_deg`` the camera's cone half-angle [deg] (a rig's; default the paper's)."""

    theta_safe_deg: float = THETA_SAFE_DEG
    ticks: int = 0
    in_fov: int = 0
    in_fov_known: int = 0
    est_kept: int = 0
    est_known: int = 0
    max_angle_true_deg: float = -np.inf
    collisions: int = 0
    qp_failures: int = 0
    overruns: int = 0
    t_first: float | None = None
    t_last: float | None = None

    def update(self, row: dict) -> None:
        self.ticks += 1
        self.t_first = row["t"] if self.t_first is None else self.t_first
        self.t_last = row["t"]
        if row.get("in_fov") is not None:
            self.in_fov_known += 1
            self.in_fov += bool(row["in_fov"])
        if row.get("angle_to_axis_deg") is not None:
            self.est_known += 1
            self.est_kept += row["angle_to_axis_deg"] <= self.theta_safe_deg
        a = row.get("angle_to_axis_true_deg")
        if a is not None:
            self.max_angle_true_deg = max(self.max_angle_true_deg, a)
        self.collisions += bool(row.get("collision"))
        self.qp_failures = max(self.qp_failures, int(row.get("qp_failures") or 0))
        self.overruns = max(self.overruns, int(row.get("overruns") or 0))

    def result(self) -> dict:
        def ratio(a, b):
            return (a / b) if b else None

        return {"ticks": self.ticks,
                "duration_s": (self.t_last - self.t_first) if self.ticks else 0.0,
                "duration_ratio": ratio(self.in_fov, self.in_fov_known),
                "max_deviation_deg": (self.max_angle_true_deg - self.theta_safe_deg)
                if np.isfinite(self.max_angle_true_deg) else None,
                "estimated_fov_kept": ratio(self.est_kept, self.est_known),
                "qp_failures": self.qp_failures, "overruns": self.overruns, "collisions": self.collisions}
