r"""The paper's measurement model and its Jacobians (Section "Proposed camera-adaptive methodology").

All quaternion quantities are vec4 (scalar first); Jacobians have 88 columns ``[a1 (44); a2 (44)]``.
The model must come from ``evaluate_model(..., parameters=True)``.
"""

from __future__ import annotations

import numpy as np

from controller.control._measurement_kernels import estimated_line_terms, lyapunov_terms, measurement_terms
from controller.kinematics import dq
from controller.kinematics.model import ModelState

__all__ = ["adaptation_parts", "camera_line", "camera_line_jacobian", "estimated_line", "measurement_jacobian",
           "complementary_jacobian", "lyapunov_row"]


def _terms(model: ModelState):
    """(ŷ, l̂_2,1, J_ŷ,â, N_â, J_t1,a, J_t2,a) of one model from the compiled kernel, computed once per model."""
    cached = model.__dict__.get("_measurement_terms")
    if cached is None:
        if model.kin[0].J_a is None:
            raise ValueError("the model needs parameter Jacobians: evaluate_model(..., parameters=True)")
        cached = model.__dict__["_measurement_terms"] = measurement_terms(
            model.pose(0), model.pose(1), model.kin[0].J_a, model.kin[1].J_a)
    return cached


def adaptation_parts(model: ModelState):
    """(r̂2, ĥ = t̂1 − t̂2, J_t1,a, J_t2,a, J_h, [0 J_r2,a]) of one model (the kernel's J_t1,a and J_t2,a), computed
    once per model: the pieces other measured points (``shaft_keypoint``) build their line Jacobians from."""
    cached = model.__dict__.get("_adaptation_parts")
    if cached is not None:
        return cached
    J_t1, J_t2 = _terms(model)[4:]
    x1, x2 = model.pose(0), model.pose(1)
    J_r2 = np.zeros((4, J_t1.shape[1] + J_t2.shape[1]))
    J_r2[:, J_t1.shape[1]:] = model.kin[1].J_a[:4]  # [0, J_r2,a]
    h = dq.translation(x1) - dq.translation(x2)
    out = model.__dict__["_adaptation_parts"] = (x2[:4], h, J_t1, J_t2, np.hstack([J_t1, -J_t2]), J_r2)
    return out


def estimated_line(model: ModelState) -> tuple[np.ndarray, np.ndarray]:
    """``ŷ = Ad(r̂2*) l̂_2,1`` (4,) in the camera frame, and ``l̂_2,1`` (4,) in the world (eq. estimated_line)."""
    cached = model.__dict__.get("_measurement_terms")
    if cached is not None:
        return cached[0], cached[1]
    return estimated_line_terms(model.pose(0), model.pose(1))


def camera_line(h: np.ndarray, r2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(Ad(r2*) l, l)`` with ``l = h/‖h‖``: the line (4,) toward a point at ``h`` (4,, pure [m]) from the
    optical centre, in the camera frame of rotation ``r2`` (4,) and in the world (:func:`estimated_line`'s
    formula for any point; the tip's own is compiled)."""
    l21 = h / np.linalg.norm(h)
    return dq.qmul(dq.qmul(dq.qconj(r2), l21), r2), l21


def measurement_jacobian(model: ModelState) -> np.ndarray:
    r"""``J_ŷ,â = B1 + B2 + B3`` (4, 88) (eq. adaptation_jacobian), with ``vec4(ŷ̇) = J_ŷ,â ȧ``.

    With ``h = t̂1 − t̂2``, ``J_h = [J_t1,a, −J_t2,a]`` and ``J_r2 = [0, J_r2,a]``:
    ``J_l21 = (I/‖h‖ + ½‖h‖⁻³ H⁺(h)(H⁺(h) + H⁻(h))) J_h`` (A2 + A3, eq. line_jacobian),
    ``B1 = H⁻(l̂ r̂2) C4 J_r2``, ``B2 = H⁻(r̂2) H⁺(r̂2*) J_l21``, ``B3 = H⁺(r̂2* l̂) J_r2``
    (computed in ``_measurement_kernels.measurement_terms``).
    """
    return _terms(model)[2]


def camera_line_jacobian(h: np.ndarray, J_h: np.ndarray, r2: np.ndarray, J_r2: np.ndarray) -> np.ndarray:
    """(4, 88) Jacobian of :func:`camera_line` given ``vec4(ḣ) = J_h ȧ`` and ``vec4(ṙ2) = J_r2 ȧ`` (each (4, 88)):
    :func:`measurement_jacobian`'s formula for any point (the tip's own is compiled; the tests hold the two equal)."""
    nh = np.linalg.norm(h)
    l21 = h / nh
    A1 = 0.5 * nh**-3 * dq.hamiplus4(h) @ (dq.hamiplus4(h) + dq.haminus4(h))
    J_l21 = (np.eye(4) / nh + A1) @ J_h  # A2 + A3 (eq. line_jacobian)
    r2c = dq.qconj(r2)
    B1 = dq.haminus4(dq.qmul(l21, r2)) @ dq.C4 @ J_r2
    B2 = dq.haminus4(r2) @ dq.hamiplus4(r2c) @ J_l21
    B3 = dq.hamiplus4(dq.qmul(r2c, l21)) @ J_r2
    return B1 + B2 + B3


def complementary_jacobian(model: ModelState) -> np.ndarray:
    """``N_â = [N_a,1; N_a,2]`` (4, 88) (eq. complementary_jacobian).

    N_a,1 = [J_t1,a 0] keeps the (unmeasured) estimated tip position (its 3 vector rows; the scalar
    row of a pure quaternion is identically 0); N_a,2 = 2 vec4(l̂_2,1)ᵀ H⁻(r̂2*) [0 J_r2,a] forbids
    rotation about the measured line, which the camera cannot see.
    """
    return _terms(model)[3]


def lyapunov_row(model: ModelState, target, gains) -> np.ndarray:
    """``x̃ᵀ J_x,â`` (88,): the adaptation must satisfy ``x̃ᵀ J_x,â ȧ ≤ 0`` (paper, weighted x̃).

    x̃ = [√(βα) t̃1, √(β(1−α)) r̃1, √(1−β) t̃2] (and √(1−β)·lever·l̃2 when the target has R2's
    neutral axis l_2,d, ``--neutral auto``); J_x,â has the matching blocks, with the rotation
    block the Jacobian of r̃1 = r̂1* r_1,d ∓ 1, ``H⁻(r_1,d) C4 J_r1,a`` (as in the task QP).
    """
    J_t1, J_t2 = _terms(model)[4:]
    row = lyapunov_terms(model.pose(0), model.pose(1), model.kin[0].J_a, J_t1, J_t2, np.asarray(target.r1, float),
                         np.asarray(target.t1, float), np.asarray(target.t2, float), gains.alpha, gains.beta)
    if getattr(target, "l2", None) is not None:  # R2's neutral axis (auto view), as in the task QP
        l, _, J_la = model.axis(parameters=True)
        row[44:] += (1 - gains.beta) * target.l2_lever**2 * (l - target.l2) @ J_la[:, 44:]
    return row
