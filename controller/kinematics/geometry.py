r"""Primitives (points, Plücker lines, planes), distances and their Jacobians, as in DQ Robotics.

Points are pure quaternions ``t`` (4,) [m]. A line is the pure dual quaternion ``l + ε m`` with
``m = p × l`` (8,). A plane is ``n + ε d_π`` with ``d_π = <p, n>`` (8,). Jacobians are numpy
arrays with one column per velocity (joint or parameter); "translation Jacobian" means the (4, k)
``J_t`` with ``vec4(ṫ) = J_t q̇``.

Semantics follow DQ Robotics' ``DQ_Kinematics`` / ``DQ_Geometry``: point-point, point-line and
line-point distances are **squared** distances [m²]; point-plane and plane-point are **signed**
distances [m]. Each ``*_residual`` is the part of the distance rate caused by the motion of the
(workspace) primitive, so ``Ḋ = J_D q̇ + residual``.
"""

from __future__ import annotations

import numpy as np

from controller.kinematics import dq

__all__ = [
    "crossmatrix4", "line_jacobian", "line_to_point_distance_jacobian", "line_to_point_residual",
    "line_to_point_squared_distance", "plane", "plane_jacobian", "plane_to_point_distance",
    "plane_to_point_distance_jacobian", "plane_to_point_residual", "plucker_line",
    "point_to_line_distance_jacobian", "point_to_line_residual", "point_to_line_squared_distance",
    "point_to_plane_distance", "point_to_plane_distance_jacobian", "point_to_plane_residual",
    "point_to_point_distance_jacobian", "point_to_point_residual", "point_to_point_squared_distance",
    "pure4", "rotated_direction", "rotation_jacobian", "translation_jacobian",
]


def _jac(J, rows: int, name: str) -> np.ndarray:
    J = np.asarray(J, dtype=np.float64)
    if J.ndim != 2 or J.shape[0] != rows:
        raise ValueError(f"{name} must have shape ({rows}, k), got {J.shape}")
    return J


def pure4(t) -> np.ndarray:
    """Point as a pure quaternion (4,) from a 3-vector or a (4,) pure quaternion [m]."""
    t = np.asarray(t, dtype=np.float64)
    if t.shape == (3,):
        return np.concatenate([[0.0], t])
    if t.shape != (4,):
        raise ValueError(f"point must have shape (3,) or (4,), got {t.shape}")
    return t


def crossmatrix4(a) -> np.ndarray:
    """(4, 4) matrix with ``vec4(a × b) = crossmatrix4(a) vec4(b)`` for pure quaternions."""
    a = pure4(a)
    _, x, y, z = a
    return np.array([[0.0, 0, 0, 0], [0, 0, -z, y], [0, z, 0, -x], [0, -y, x, 0]])


def _unit(v, name: str) -> np.ndarray:
    """``v`` as a normalised pure quaternion (4,); ValueError naming ``name`` when it is zero."""
    v = pure4(v)
    n = np.linalg.norm(v)
    if n == 0:
        raise ValueError(f"{name} must be non-zero")
    return v / n


def plucker_line(direction, point) -> np.ndarray:
    """Line ``l + ε (p × l)`` (8,) through ``point`` along the (normalised) ``direction``."""
    l = _unit(direction, "direction")
    return np.concatenate([l, dq.cross(pure4(point), l)])


def plane(normal, point) -> np.ndarray:
    """Plane ``n + ε <p, n>`` (8,) through ``point`` with the (normalised) ``normal``."""
    n = _unit(normal, "normal")
    return np.concatenate([n, [np.dot(pure4(point), n)], np.zeros(3)])


# -- pose-Jacobian converters ---------------------------------------------------------------------
def translation_jacobian(J_x, x) -> np.ndarray:
    """(4, k) translation Jacobian: ``2 H⁻(P(x)*) J_D + 2 H⁺(D(x)) C4 J_P``."""
    J_x = _jac(J_x, 8, "J_x")
    x = dq.dq(x)
    return 2.0 * (dq.haminus4(dq.qconj(x[:4])) @ J_x[4:] + dq.hamiplus4(x[4:]) @ dq.C4 @ J_x[:4])


def rotation_jacobian(J_x) -> np.ndarray:
    """(4, k) rotation Jacobian (the primary rows of the pose Jacobian)."""
    return _jac(J_x, 8, "J_x")[:4]


def rotated_direction(J_x, x, v_c) -> tuple[np.ndarray, np.ndarray]:
    """World direction ``v = r v_c r*`` (4,) of an effector-frame direction ``v_c`` (3,) and its (4, k) Jacobian
    (``J_x`` the (8, k) pose Jacobian of ``x``)."""
    v_c = pure4(v_c)
    r = x[:4]
    v = dq.qmul(dq.qmul(r, v_c), dq.qconj(r))
    J_v = (dq.haminus4(dq.qmul(v_c, dq.qconj(r))) + dq.hamiplus4(dq.qmul(r, v_c)) @ dq.C4) @ J_x[:4]
    return v, J_v


def line_jacobian(J_x, x, l_c) -> np.ndarray:
    """(8, k) Jacobian of the line through the origin of ``x`` along ``l_c`` (effector frame)."""
    J_x = _jac(J_x, 8, "J_x")
    x = dq.dq(x)
    l, J_rx = rotated_direction(J_x, x, l_c)
    J_t = translation_jacobian(J_x, x)
    J_mx = crossmatrix4(l).T @ J_t + crossmatrix4(dq.translation(x)) @ J_rx
    return np.vstack([J_rx, J_mx])


def plane_jacobian(J_x, x, n_c) -> np.ndarray:
    """(8, k) Jacobian of the plane through the origin of ``x`` with normal ``n_c`` (effector frame)."""
    J_x = _jac(J_x, 8, "J_x")
    x = dq.dq(x)
    n, J_n = rotated_direction(J_x, x, n_c)
    J_t = translation_jacobian(J_x, x)
    J_d = n @ J_t + dq.translation(x) @ J_n
    return np.vstack([J_n, J_d[None, :], np.zeros((3, J_x.shape[1]))])


# -- distances ------------------------------------------------------------------------------------
def point_to_point_squared_distance(t, p) -> float:
    """Squared distance ‖t − p‖² [m²]."""
    d = pure4(t) - pure4(p)
    return float(d @ d)


def point_to_line_squared_distance(t, l_dq) -> float:
    """Squared distance ‖t × l − m‖² [m²] from point ``t`` to line ``l_dq``."""
    l_dq = dq.dq(l_dq)
    e = dq.cross(pure4(t), l_dq[:4]) - l_dq[4:]
    return float(e @ e)


line_to_point_squared_distance = point_to_line_squared_distance


def point_to_plane_distance(t, pi) -> float:
    """Signed distance ``<t, n> − d_π`` [m] (positive on the normal's side)."""
    pi = dq.dq(pi)
    return float(pure4(t) @ pi[:4] - pi[4])


plane_to_point_distance = point_to_plane_distance


# -- distance Jacobians and residuals -------------------------------------------------------------
def point_to_point_distance_jacobian(J_t, t, p) -> np.ndarray:
    """(1, k) Jacobian of the squared distance ‖t − p‖²: ``2 vec4(t − p)ᵀ J_t``."""
    return (2.0 * ((pure4(t) - pure4(p)) @ _jac(J_t, 4, "J_t")))[None, :]


def point_to_point_residual(t, p, p_dot) -> float:
    """Residual ``2 <t − p, −ṗ>`` [m²/s] of a moving workspace point ``p``."""
    return float(2.0 * (pure4(t) - pure4(p)) @ (-pure4(p_dot)))


def point_to_line_distance_jacobian(J_t, t, l_dq) -> np.ndarray:
    """(1, k) Jacobian of the squared point-line distance: ``2 vec4(t×l − m)ᵀ crossmatrix4(l)ᵀ J_t``."""
    l_dq = dq.dq(l_dq)
    l = l_dq[:4]
    e = dq.cross(pure4(t), l) - l_dq[4:]
    return (2.0 * (e @ crossmatrix4(l).T @ _jac(J_t, 4, "J_t")))[None, :]


def point_to_line_residual(t, l_dq, l_dq_dot) -> float:
    """Residual ``2 <t × l̇ − ṁ, t × l − m>`` [m²/s] of a moving workspace line."""
    l_dq, ld = dq.dq(l_dq), dq.dq(l_dq_dot)
    t = pure4(t)
    return float(2.0 * (dq.cross(t, ld[:4]) - ld[4:]) @ (dq.cross(t, l_dq[:4]) - l_dq[4:]))


def point_to_plane_distance_jacobian(J_t, t, pi) -> np.ndarray:
    """(1, k) Jacobian of the signed point-plane distance: ``vec4(n)ᵀ J_t``."""
    return (dq.dq(pi)[:4] @ _jac(J_t, 4, "J_t"))[None, :]


def point_to_plane_residual(t, pi_dot) -> float:
    """Residual ``<t, ṅ> − ḋ_π`` [m/s] of a moving workspace plane."""
    pd = dq.dq(pi_dot)
    return float(pure4(t) @ pd[:4] - pd[4])


def line_to_point_distance_jacobian(J_line, l_dq, p) -> np.ndarray:
    """(1, k) Jacobian of the squared line-point distance: ``2 vec4(p×l − m)ᵀ (crossmatrix4(p) J_l − J_m)``."""
    J_line = _jac(J_line, 8, "J_line")
    l_dq = dq.dq(l_dq)
    p = pure4(p)
    e = dq.cross(p, l_dq[:4]) - l_dq[4:]
    return (2.0 * (e @ (crossmatrix4(p) @ J_line[:4] - J_line[4:])))[None, :]


def line_to_point_residual(l_dq, p, p_dot) -> float:
    """Residual ``2 <ṗ × l, p × l − m>`` [m²/s] of a moving workspace point."""
    l_dq = dq.dq(l_dq)
    p = pure4(p)
    return float(2.0 * dq.cross(pure4(p_dot), l_dq[:4]) @ (dq.cross(p, l_dq[:4]) - l_dq[4:]))


def plane_to_point_distance_jacobian(J_pi, p) -> np.ndarray:
    """(1, k) Jacobian of the signed plane-point distance: ``vec4(p)ᵀ J_n − J_d``."""
    J_pi = _jac(J_pi, 8, "J_pi")
    return (pure4(p) @ J_pi[:4] - J_pi[4])[None, :]


def plane_to_point_residual(pi, p_dot) -> float:
    """Residual ``<ṗ, n>`` [m/s] of a moving workspace point."""
    return float(pure4(p_dot) @ dq.dq(pi)[:4])
