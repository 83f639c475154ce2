r"""A second image keypoint: a point on the drill shaft, ``d`` behind the tip along the drill axis.

The paper measures one point (the tip) and names "additional task-space measurements" as future work.
This module adds the shaft point ``t̂_s = t̂1 − d â`` with ``â = r̂1 k r̂1*`` the drill axis (R1's
effector +z, world; ``controller.kinematics.axes``), measured like the tip: the unit line
from the optical centre to its pixel. All quaternions are vec4 (scalar first); Jacobians have 88
columns ``[a1 (44); a2 (44)]``; the model must come from ``evaluate_model(..., parameters=True)``.

Estimated shaft line and its Jacobian
-------------------------------------
``ĥ_s = t̂_s − t̂2``, ``l̂_s = ĥ_s/‖ĥ_s‖``, ``ŷ_s = Ad(r̂2*) l̂_s``: the tip's formulas (eq. estimated_line,
adaptation_jacobian) with ``ĥ`` replaced, so ``J_ŷs,â = B1 + B2 + B3`` with
``J_h = [J_t1,a − d J_â,a, −J_t2,a]`` and ``J_â,a = (H⁻(k r̂1*) + H⁺(r̂1 k) C4) J_r1,a``
(from ``ȧ = ṙ1 k r̂1* + r̂1 k ṙ1*``).

Complementary Jacobian with two lines
-------------------------------------
The two lines depend on the scene only through the tip in the camera frame ``R̂2ᵀ(t̂1 − t̂2)`` (3 DoF) and
the drill axis in the camera frame ``R̂2ᵀ â`` (2 DoF); the 4 measured DoF leave invisible, to first order:
(i) a rigid motion of the whole scene (6: world translation and rotation); (ii) the drill's spin about
its own axis (both points lie on it); (iii) one depth/tilt combination (the tip sliding along its line
while the axis tilts to keep the shaft point on its line). The paper's rows change as follows.

- ``N_a,1 = [J_t1,a 0]`` (3 rows) stays. A common translation of tip and camera is invisible to any
  number of image points, so the world position of the tip is still unknown and stays anchored where
  the task controller puts it. What the shaft point adds is the tip's *depth relative to the camera*
  (the pixel distance of the two points, ≈ f d sin∠(â, l̂)/‖ĥ‖); it is corrected through t̂2 (the camera
  moves along the line), which ``N_a,1`` does not restrict.
- ``N_a,2`` (no camera roll about l̂_2,1) is dropped: a roll of the camera relative to the drill turns
  the shaft pixel about the tip pixel, so it is measured and must stay free. Only a common roll of
  camera and drill is invisible; like the two other world rotations (which the paper never
  constrained) it is left to the damping Λ_a, whose σ-weighting splits a measured roll between the
  camera (σ 1°) and the drill (σ 0.2°) by their priors instead of forcing it onto one of them.
- A new row replaces it, the drill's spin (ii), the exact counterpart of ``N_a,2``:
  ``⟨â, ω̂1⟩ = 0`` with ``ω̂1 = 2 ṙ1 r̂1*``, i.e. ``N_a,s = 2 vec4(â)ᵀ H⁻(r̂1*) [J_r1,a 0]``.

So ``N_â = [N_a,1; N_a,s]`` is again (4, 88). When the two lines nearly coincide (the drill seen end-on,
angle between ŷ and ŷ_s below ``min_separation_rad``) the camera roll is invisible again: the caller
then uses the tip alone and the paper's ``N_â`` (:func:`lines_separated`).

The Lyapunov row is unchanged: x̃ = [t̃1, r̃1, t̃2] is the task error of the *estimated* model against the
task targets, a function of â and q only, not of what is measured; its row ``x̃ᵀ J_x,â`` already has the
r̂1 block, which the paper's N left inert (R1 parameters could then only move t̂1, forbidden) and which
the shaft point now exercises.
"""

from __future__ import annotations

import numpy as np

from controller.control.measurement_model import (
    adaptation_parts,
    camera_line,
    camera_line_jacobian,
    estimated_line,
    measurement_jacobian,
)
from controller.kinematics import dq
from controller.kinematics.geometry import rotated_direction
from controller.kinematics.model import ModelState

__all__ = ["SHAFT_DISTANCE_M", "MIN_SEPARATION_RAD", "shaft_point", "shaft_line", "shaft_jacobian",
           "stacked_line", "stacked_jacobian", "two_point_complementary_jacobian", "lines_separated"]

#: d [m]: the shaft keypoint's distance behind the tip along the drill axis. 5 mm, not 10: the image spans
#: ≈ 20 × 11 mm at the focus distance (f ≈ 39 000 px), and 10 mm behind the tip lies ≈ 930 px from it in
#: the paper's view, out of the image whenever the tip is off-centre toward that side.
SHAFT_DISTANCE_M = 0.005
MIN_SEPARATION_RAD = np.deg2rad(0.05)  # below: the two lines count as one (drill seen end-on)

_Z = np.array([0.0, 0.0, 1.0])


def _check_distance(d: float) -> float:
    d = float(d)
    if not (np.isfinite(d) and d > 0):
        raise ValueError(f"shaft distance must be > 0 m, got {d}")
    return d


def shaft_point(model: ModelState, d: float = SHAFT_DISTANCE_M) -> np.ndarray:
    """``t_s = t1 − d a`` (3,) [m], world: the point ``d`` [m] behind R1's tip along its drill axis."""
    d = _check_distance(d)
    return model.translation(0) - d * model.drill_axis()


def _axis_parts(model: ModelState, d: float):
    """``(ĥ_s (4,), J_h,s (4, 88))`` of the shaft point, ``â`` (4,) and ``H⁻(r̂1*)[J_r1,a 0]`` (4, 88)."""
    r2, _, J_t1, J_t2, _, _ = adaptation_parts(model)
    x1 = model.pose(0)
    J_a1 = model.kin[0].J_a
    a, J_ax = rotated_direction(J_a1, x1, _Z)  # (4,), (4, 44)
    h_s = dq.translation(x1) - d * a - dq.translation(model.pose(1))
    J_hs = np.hstack([J_t1 - d * J_ax, -J_t2])
    J_r1 = np.zeros((4, 88))
    J_r1[:, :44] = J_a1[:4]
    return h_s, J_hs, a, dq.haminus4(dq.qconj(x1[:4])) @ J_r1, r2


def shaft_line(model: ModelState, d: float = SHAFT_DISTANCE_M) -> tuple[np.ndarray, np.ndarray]:
    """``ŷ_s = Ad(r̂2*) l̂_s`` (4,) in the camera frame and ``l̂_s`` (4,) in the world."""
    d = _check_distance(d)
    x1, x2 = model.pose(0), model.pose(1)
    a = dq.qmul(dq.qmul(x1[:4], np.array([0.0, 0.0, 0.0, 1.0])), dq.qconj(x1[:4]))
    return camera_line(dq.translation(x1) - d * a - dq.translation(x2), x2[:4])


def shaft_jacobian(model: ModelState, d: float = SHAFT_DISTANCE_M) -> np.ndarray:
    """``J_ŷs,â`` (4, 88), with ``vec4(ŷ̇_s) = J_ŷs,â ȧ``."""
    d = _check_distance(d)
    h_s, J_hs, _, _, r2 = _axis_parts(model, d)
    _, _, _, _, _, J_r2 = adaptation_parts(model)
    return camera_line_jacobian(h_s, J_hs, r2, J_r2)


def stacked_line(model: ModelState, d: float = SHAFT_DISTANCE_M) -> np.ndarray:
    """``[ŷ; ŷ_s]`` (8,): the tip's and the shaft point's lines in the camera frame."""
    return np.concatenate([estimated_line(model)[0], shaft_line(model, d)[0]])


def stacked_jacobian(model: ModelState, d: float = SHAFT_DISTANCE_M) -> np.ndarray:
    """``[J_ŷ,â; J_ŷs,â]`` (8, 88)."""
    return np.vstack([measurement_jacobian(model), shaft_jacobian(model, d)])


def two_point_complementary_jacobian(model: ModelState, d: float = SHAFT_DISTANCE_M) -> np.ndarray:
    """``N_â = [N_a,1; N_a,s]`` (4, 88) for the two lines (module docstring): the tip held (3 rows) and no
    spin of the drill about its axis, ``2 vec4(â)ᵀ H⁻(r̂1*) [J_r1,a 0]`` (1 row)."""
    d = _check_distance(d)
    _, _, J_t1, _, _, _ = adaptation_parts(model)
    _, _, a, W1, _ = _axis_parts(model, d)
    N1 = np.zeros((3, 88))
    N1[:, :44] = J_t1[1:]
    return np.vstack([N1, (2.0 * a @ W1)[None]])


def lines_separated(y_tip: np.ndarray, y_shaft: np.ndarray, min_separation_rad: float = MIN_SEPARATION_RAD) -> bool:
    """Whether the angle between two unit lines (4,) is at least ``min_separation_rad`` [rad]."""
    angle = np.arctan2(np.linalg.norm(np.cross(y_tip[1:], y_shaft[1:])), float(y_tip[1:] @ y_shaft[1:]))
    return bool(angle >= min_separation_rad)
