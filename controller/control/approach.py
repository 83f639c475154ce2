"""Safe motion between where the tip is and where a trajectory wants it.

Two pieces, both pure functions with the caps passed in:

- :func:`plan_approach`: a straight line from the current tip to a target point with a trapezoidal
  speed profile (accelerate at ``max_accel``, cruise at ``speed``, brake to rest), sampled as a
  :class:`~controller.runtime.commands.Trajectory`. Start and resume run one before the trajectory itself,
  so the tip never jumps to the first point.
- :func:`limit_rotation_error`: the same for the drill's rotation, against the angular speed cap.
- :func:`limit_tip_error`: the last guard in the core, every tick: the task QP's tip velocity
  demand ``η_q (t_d − t̂) + ṫ_d`` is kept inside ``max_speed`` by pulling the target toward the
  current tip and scaling the feed-forward. Whatever moves the target or the model (a mode
  switch, an estimate reset, an e-stop reset, a teleop target that ran ahead), the task never asks
  for a faster tip than the cap.
"""

from __future__ import annotations

import math

import numpy as np

from controller.control.trajectory import Trajectory, slerp

__all__ = ["APPROACH_SPEED_FRACTION", "MIN_APPROACH_M", "approach_profile", "plan_approach", "limit_tip_error",
           "limit_rotation_error", "rotation_angle"]

#: the approach cruises at this fraction of the tip speed cap: the cap holds for the *real* tip
#: too, whose velocity differs from the model's by the Jacobian error (a few per cent in sim)
APPROACH_SPEED_FRACTION = 0.75
#: closer than this [m] to the target: no approach, the task QP closes the gap within the cap
MIN_APPROACH_M = 2e-4


def approach_profile(distance: float, speed: float, accel: float) -> tuple[float, float]:
    """``(duration [s], peak speed [m/s])`` of a rest-to-rest trapezoid over ``distance`` [m].

    A triangle (peak ``sqrt(distance · accel)``) where the distance is too short to reach ``speed``.
    """
    if distance <= 0:
        return 0.0, 0.0
    if not (speed > 0 and accel > 0):
        raise ValueError(f"speed and accel must be > 0, got {speed}, {accel}")
    peak = min(speed, math.sqrt(distance * accel))
    return distance / peak + peak / accel, peak


def plan_approach(p_from, p_to, max_speed: float, max_accel: float, dt: float = 0.02,
                  speed_fraction: float = APPROACH_SPEED_FRACTION) -> Trajectory:
    """Rest-to-rest straight line from ``p_from`` to ``p_to`` (3,) [m] as a trajectory from t = 0 [s].

    Cruise speed ``speed_fraction · max_speed`` [m/s], acceleration ``speed_fraction · max_accel``
    [m/s²], sampled every ``dt`` [s] (the last sample exactly at ``p_to``). Finite differences of
    the samples stay within both caps, so :func:`~controller.runtime.commands.validate_trajectory` accepts it.
    """
    p0, p1 = np.asarray(p_from, dtype=float), np.asarray(p_to, dtype=float)
    d = p1 - p0
    dist = float(np.linalg.norm(d))
    v, a = speed_fraction * max_speed, speed_fraction * max_accel
    T, peak = approach_profile(dist, v, a)
    if T == 0.0:
        return Trajectory([0.0], p1[None])
    t = np.append(np.arange(0.0, T, dt), T)
    t_a = peak / a  # end of the acceleration phase [s]
    s = np.where(t < t_a, 0.5 * a * t**2,
                 np.where(t <= T - t_a, 0.5 * a * t_a**2 + peak * (t - t_a), dist - 0.5 * a * (T - t) ** 2))
    s = np.clip(s, 0.0, dist)
    return Trajectory(t, p0 + np.outer(s / dist, d))


def limit_tip_error(t_hat: np.ndarray, t_d: np.ndarray, t_d_dot: np.ndarray, eta: float,
                    max_speed: float) -> tuple[np.ndarray, np.ndarray, bool]:
    """``(t_d', ṫ_d', limited)`` such that ``‖η (t_d' − t̂)‖ + ‖ṫ_d'‖ ≤ max_speed``.

    ``t_hat`` the estimated tip (3,) [m], ``t_d`` the target (3,) [m], ``t_d_dot`` its feed-forward
    (3,) [m/s], ``eta`` the task gain η_q [1/s]. The feed-forward is scaled down to ``max_speed``
    first, then the error to what is left; ``limited`` says whether anything changed. The direction
    of both is kept.
    """
    ff = float(np.linalg.norm(t_d_dot))
    limited = False
    if ff > max_speed:
        t_d_dot, ff, limited = t_d_dot * (max_speed / ff), max_speed, True
    e = t_d - t_hat
    err = float(np.linalg.norm(e))
    allowed = (max_speed - ff) / eta
    if err > allowed:
        t_d, limited = t_hat + e * (allowed / err), True
    return t_d, t_d_dot, limited


def rotation_angle(r_a: np.ndarray, r_b: np.ndarray) -> float:
    """Angle [rad] of the rotation between unit quaternions ``r_a`` and ``r_b`` (qw, qx, qy, qz)."""
    return 2.0 * math.acos(min(1.0, abs(float(np.dot(r_a, r_b)))))


def limit_rotation_error(r_hat: np.ndarray, r_d: np.ndarray, eta: float, max_angular: float) -> np.ndarray:
    """The rotation target, pulled toward ``r_hat`` along the shortest arc so that ``η · angle ≤ max_angular``.

    ``r_hat`` the estimated drill rotation, ``r_d`` the target (unit quaternions), ``eta`` η_q [1/s],
    ``max_angular`` [rad/s]: the task then never asks the drill to turn faster than the cap.
    """
    angle, allowed = rotation_angle(r_hat, r_d), max_angular / eta
    if angle <= allowed:
        return r_d
    return slerp(r_hat, r_d, allowed / angle)
