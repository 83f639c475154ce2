"""Drill-axis rotation teleop: the operator's drill rates, integrated into the held drill rotation.

The drill axis ``a`` is the tip frame's +z in the world (from the shank toward the bit's tip; at the
start :data:`~controller.control.scenario.DRILL_AXIS_START`). The operator commands three *drill rates*
[rad/s] in a frame with axes ``e_x``, ``e_y`` (the world's, or the camera's: image right, image
down): ``(tilt_x, tilt_y, spin)``.

- ``tilt_x > 0`` leans the drill toward ``+e_x``: its shank direction ``s = −a`` turns about the tip
  (which the task holds) toward ``+e_x`` and not along ``e_y``, i.e. about ``e_y`` projected
  perpendicular to the drill (a tilt never spins it). In camera axes, "tilt right" thus moves the
  shank straight right in the image: the image of the point ``tip + L s`` moves toward +u, not in v,
  relative to the image of the tip (exactly so for an orthographic view, to first order near the
  image centre where the tip is kept). In world axes the shank moves toward +x seen from above.
- ``tilt_y`` the same toward ``+e_y``, about ``e_x`` projected (camera axes: image down; the
  console's "tilt up" sends −).
- ``spin > 0`` turns the drill about ``+a`` (right-handed).

The held rotation integrates the resulting world angular velocity (:func:`integrate_rotation`);
:func:`clamp_tilt` keeps the drill axis within :data:`MAX_DRILL_TILT_DEG` of its start axis. All
quaternions are unit (qw, qx, qy, qz), world frame.
"""

from __future__ import annotations

import math

import numpy as np

from controller.kinematics import dq
from controller.kinematics.axes import drill_axis

__all__ = ["MAX_DRILL_TILT_DEG", "drill_angular_velocity", "integrate_rotation", "tilt_deg",
           "clamp_tilt"]

#: the drill axis stays within this angle [deg] of its start axis under teleop (tilt is clamped there)
MAX_DRILL_TILT_DEG = 30.0


def drill_angular_velocity(rates, frame_R: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """World angular velocity ω (3,) [rad/s] of the drill rates ``(tilt_x, tilt_y, spin)`` [rad/s].

    ``frame_R`` (3, 3) the rotation of the operator's axes frame in the world (its columns ``e_x``,
    ``e_y``, ``e_z``; identity for world axes); ``axis`` (3,) the current drill axis (unit, world).
    A tilt with no direction (the drill along ``e_x`` or ``e_y``) contributes nothing.
    """
    tilt_x, tilt_y, spin = (float(x) for x in rates)
    a = np.asarray(axis, dtype=float)
    s = -a
    w = spin * a
    for rate, e_to, e_about in ((tilt_x, frame_R[:, 0], frame_R[:, 1]), (tilt_y, frame_R[:, 1], frame_R[:, 0])):
        k = e_about - np.dot(e_about, a) * a  # the other axis, perpendicular to the drill
        n = float(np.linalg.norm(k))
        if rate == 0.0 or n < 1e-6:
            continue
        k = k / n
        toward = float(np.dot(np.cross(k, s), e_to))  # the shank moves along k × s: its share along e_to
        if abs(toward) > 1e-6:
            w = w + rate * math.copysign(1.0, toward) * k
    return w


def integrate_rotation(r: np.ndarray, omega: np.ndarray, dt: float) -> np.ndarray:
    """``r`` (4,) turned by the world angular velocity ``omega`` (3,) [rad/s] for ``dt`` [s]: exp(ω dt) ⊗ r."""
    phi = np.asarray(omega, dtype=float) * dt
    angle = float(np.linalg.norm(phi))
    if angle == 0.0:
        return np.asarray(r, dtype=float)
    dr = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * phi / angle])
    out = dq.qmul(dr, np.asarray(r, dtype=float))
    return out / np.linalg.norm(out)


def tilt_deg(axis: np.ndarray, axis0: np.ndarray) -> float:
    """Angle [deg] between the drill axis ``axis`` and its start axis ``axis0`` (both unit, (3,))."""
    (ax, ay, az), (bx, by, bz) = (float(x) for x in axis), (float(x) for x in axis0)
    cross = math.sqrt((ay * bz - az * by) ** 2 + (az * bx - ax * bz) ** 2 + (ax * by - ay * bx) ** 2)
    return math.degrees(math.atan2(cross, ax * bx + ay * by + az * bz))


def clamp_tilt(r_new: np.ndarray, r_old: np.ndarray, axis0: np.ndarray,
               limit_deg: float = MAX_DRILL_TILT_DEG) -> tuple[np.ndarray, bool]:
    """``(r, clamped)``: ``r_new`` with its axis pulled back into the cone of ``limit_deg`` [deg]
    about ``axis0`` by the smallest rotation (the spin about the drill axis is kept).

    A tilt that does not grow is always allowed, and one that started outside the cone (a
    trajectory's orientation) may shrink but never grow: the bound is ``max(limit, tilt of r_old)``.
    """
    a_new, a0 = drill_axis(r_new), np.asarray(axis0, dtype=float)
    bound = max(limit_deg, tilt_deg(drill_axis(r_old), a0))
    tilt = tilt_deg(a_new, a0)
    if tilt <= bound:
        return r_new, False
    k = np.cross(a_new, a0)
    n = float(np.linalg.norm(k))
    if n < 1e-12:  # exactly opposite the start axis: no unique way back, keep the old rotation
        return np.asarray(r_old, dtype=float), True
    back = math.radians(tilt - bound) * k / n  # turns a_new toward a0 by the excess
    return integrate_rotation(r_new, back, 1.0), True
