r"""Serial DH chains with the 6 + 4n + 6 parameter vector: fkm, pose and parameter Jacobians.

Parameter vector ``a`` (docs/architecture.md, the layout of Marinho & Adorno 2022):
``[x_b, y_b, z_b, α_b, β_b, γ_b,  (θ_i, d_i, a_i, α_i) for i = 1..n,  x_e, y_e, z_e, α_e, β_e, γ_e]``
(metres and radians). Base and effector poses are ``t · r_x(α) r_y(β) r_z(γ)``; link i is the standard
DH transform ``Rz(θ̄_i) Tz(d̄_i) Tx(a_i) Rx(α_i)`` with ``θ̄ = θ + q`` (revolute) or ``d̄ = d + q``
(prismatic). So ``x = base · x_1 ⋯ x_n · effector``.

Every derivative of the pose with respect to a joint or a parameter has the form
``∂x/∂s = ½ Ad(x_pre, w) x`` for a pure dual quaternion ``w`` (a unit rotation axis, or ε times a unit
translation direction) in some intermediate frame ``x_pre``. ``Ad(x_pre, w)`` is a world-frame
Plücker line (or a pure dual direction), so all columns come out of one batched computation:
``J = ½ haminus8(x) L`` with L (8 × k) the stacked lines (computed by the compiled kernel in
:mod:`controller.kinematics._kernels`). The joint Jacobian is a column subset of
the parameter Jacobian (θ columns for revolute joints, d columns for prismatic).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from controller.kinematics import dq
from controller.kinematics._kernels import chain_eval

__all__ = ["DHChain", "ChainKinematics", "direction_jacobian", "point_jacobian", "pose_from_xyz_rpy",
           "xyz_rpy_from_pose"]


def _quat_xyz(al: float, be: float, ga: float) -> list:
    """Unit quaternion of r_x(α) r_y(β) r_z(γ), as a list (w, x, y, z)."""
    ca, sa = math.cos(al / 2), math.sin(al / 2)
    cb, sb = math.cos(be / 2), math.sin(be / 2)
    cg, sg = math.cos(ga / 2), math.sin(ga / 2)
    # (ca + sa i)(cb + sb j) = ca cb + sa cb i + ca sb j + sa sb k; then times (cg + sg k)
    w, x, y, z = ca * cb, sa * cb, ca * sb, sa * sb
    return [w * cg - z * sg, x * cg + y * sg, y * cg - x * sg, z * cg + w * sg]


def pose_from_xyz_rpy(v) -> np.ndarray:
    """Pose ``t · r_x(α) r_y(β) r_z(γ)`` (8,) from ``(x, y, z, α, β, γ)`` [m, rad]."""
    v = np.asarray(v, dtype=np.float64)
    if v.shape != (6,):
        raise ValueError(f"pose 6-vector must have shape (6,), got {v.shape}")
    return dq.from_rt(np.array(_quat_xyz(*v[3:].tolist())), v[:3])


def xyz_rpy_from_pose(x) -> np.ndarray:
    """``(x, y, z, α, β, γ)`` [m, rad] (6,) of a unit dual quaternion, the inverse of :func:`pose_from_xyz_rpy`.

    The rotation is split as ``r_x(α) r_y(β) r_z(γ)`` by peeling one factor at a time off its matrix
    (α from the third column, then β, then γ from what is left), so the pose is rebuilt to rounding
    even at gimbal lock (β = ±π/2, where only α ± γ is defined and γ takes the rest). Ranges:
    α, γ ∈ (−π, π], β ∈ [−π/2, π/2]. ``x`` and ``−x`` give the same 6-vector;
    ``pose_from_xyz_rpy`` of it is ``x`` or ``−x``.
    """
    x = dq.dq(x)
    if x.shape != (8,):
        raise ValueError(f"pose must have shape (8,), got {x.shape}")
    if not dq.is_unit(x, tol=1e-9):
        raise ValueError("pose must be a unit dual quaternion")
    R = dq.rotation_matrix(x[:4])
    al = math.atan2(-R[1, 2], R[2, 2])
    ca, sa = math.cos(al), math.sin(al)
    M = np.array([[1.0, 0, 0], [0, ca, sa], [0, -sa, ca]]) @ R  # r_x(α)ᵀ R = r_y(β) r_z(γ)
    be = math.atan2(M[0, 2], M[2, 2])
    cb, sb = math.cos(be), math.sin(be)
    N = np.array([[cb, 0, -sb], [0, 1.0, 0], [sb, 0, cb]]) @ M  # r_y(β)ᵀ M = r_z(γ)
    ga = math.atan2(N[1, 0], N[0, 0])
    t = dq.vec3(dq.translation(x))
    return np.array([t[0], t[1], t[2], al, be, ga]) + 0.0  # + 0.0: no −0.0 in the output


class ChainKinematics(NamedTuple):
    """Everything one evaluation of a chain gives, at one ``(q, a)``.

    Attributes:
        x: effector pose, (8,).
        J_x: pose Jacobian ``vec8(ẋ) = J_x q̇``, (8, n).
        J_a: parameter Jacobian ``vec8(ẋ) = J_a ȧ``, (8, p), or None if not asked for.
        frames_R: rotation matrices of base and frames 1..n, (n+1, 3, 3).
        frames_p: origins of base and frames 1..n [m], (n+1, 3).
        twists: (6, p) world-frame twist of each parameter column (joint columns: ``joint_columns``): rows 0–2
            the angular part ω, rows 3–5 the dual part ṫ − ω × t, so that a point p fixed to the
            moving frame has ṗ = ω × p + dual, and ``J = ½ haminus8(x) [0, ω, 0, dual]``.
        t: translation of ``x`` (3,) [m]; R_x: rotation matrix of ``x`` (3, 3).
        joint_twists: (6, n) the joint columns of ``twists``.
    """

    x: np.ndarray
    J_x: np.ndarray
    J_a: np.ndarray | None
    frames_R: np.ndarray
    frames_p: np.ndarray
    twists: np.ndarray
    t: np.ndarray
    R_x: np.ndarray
    joint_twists: np.ndarray


class DHChain:
    """A serial chain of standard-DH links with revolute (0) and prismatic (1) joints.

    The nominal table given here is only used by :meth:`parameters`; every kinematic function takes
    the full parameter vector ``a`` explicitly, so the same chain evaluates the true and the
    estimated model.
    """

    def __init__(self, theta, d, a, alpha, joint_types) -> None:
        cols = [np.asarray(v, dtype=np.float64).ravel() for v in (theta, d, a, alpha)]
        jt = np.asarray(joint_types).ravel()
        n = cols[0].size
        for name, v in zip(("theta", "d", "a", "alpha", "joint_types"), (*cols, jt), strict=False):
            if v.size != n:
                raise ValueError(f"{name} must have {n} entries (one per joint), got {v.size}")
        if n == 0:
            raise ValueError("theta must have at least one joint")
        if not np.all(np.isin(jt, (0, 1))):
            raise ValueError(f"joint_types must be 0 (revolute) or 1 (prismatic), got {jt.tolist()}")
        self.n = n
        self.p = 6 + 4 * n + 6
        self.theta, self.d, self.a, self.alpha = cols
        self.joint_types = jt.astype(int)
        self._revolute = self.joint_types == 0
        # column of J_a that is the joint column: θ_i (index 6+4i) or d_i (6+4i+1)
        self.joint_columns = 6 + 4 * np.arange(n) + self.joint_types

    # ----------------------------------------------------------------------------------------
    def parameters(self, base=(0, 0, 0, 0, 0, 0), effector=(0, 0, 0, 0, 0, 0)) -> np.ndarray:
        """Parameter vector ``(6 + 4n + 6,)`` from the nominal DH table, base and effector 6-tuples."""
        base = self._vec(base, 6, "base")
        effector = self._vec(effector, 6, "effector")
        dh = np.stack([self.theta, self.d, self.a, self.alpha], axis=1).ravel()
        return np.concatenate([base, dh, effector])

    @staticmethod
    def _vec(v, size: int, name: str) -> np.ndarray:
        arr = np.asarray(v, dtype=np.float64)
        if arr.shape != (size,):
            raise ValueError(f"{name} must have shape ({size},), got {arr.shape}")
        return arr

    def _check(self, q, a) -> tuple[np.ndarray, np.ndarray]:
        if type(q) is np.ndarray and type(a) is np.ndarray and q.shape == (self.n,) and a.shape == (self.p,):
            if q.dtype == np.float64 and a.dtype == np.float64:
                return q, a
        return self._vec(q, self.n, "q"), self._vec(a, self.p, "a")

    # ----------------------------------------------------------------------------------------
    def evaluate(self, q, a, *, to_link: int | None = None, parameters: bool = True) -> ChainKinematics:
        """Pose, joint and (optionally) parameter Jacobians in one pass (compiled kernel).

        Args:
            q: joint positions (n,) [rad or m].
            a: parameter vector (p,).
            to_link: 0-based frame index: pose of frame ``to_link`` (base included, effector not);
                Jacobian columns of later joints/parameters are zero. None = full chain + effector.
            parameters: also return the (8, p) parameter Jacobian.
        """
        q, a = self._check(q, a)
        n = self.n
        if to_link is not None and not (0 <= int(to_link) < n):
            raise ValueError(f"to_link must be in [0, {n - 1}], got {to_link}")
        last = n if to_link is None else int(to_link) + 1
        e = np.empty
        x, R, P, L, t, R_x, J, J_q, tw_q = (e(8), e((n + 1, 3, 3)), e((n + 1, 3)), e((6, self.p)), e(3), e((3, 3)),
                                            e((8, self.p)), e((8, n)), e((6, n)))
        chain_eval(q, a, self.joint_types, self.joint_columns, last, x, R, P, L, t, R_x, J, J_q, tw_q)
        return ChainKinematics(x, J_q, J if parameters else None, R, P, L, t, R_x, tw_q)

    # ----------------------------------------------------------------------------------------
    def fkm(self, q, a, to_link: int | None = None) -> np.ndarray:
        """Pose (8,) of the effector (base and effector included), or of frame ``to_link`` (no effector)."""
        return self.evaluate(q, a, to_link=to_link, parameters=False).x

    def pose_jacobian(self, q, a, to_link: int | None = None) -> np.ndarray:
        """Joint pose Jacobian (8, n): ``vec8(ẋ) = J q̇``."""
        return self.evaluate(q, a, to_link=to_link, parameters=False).J_x

    def parameter_jacobian(self, q, a, to_link: int | None = None) -> np.ndarray:
        """Parameter pose Jacobian (8, p): ``vec8(ẋ) = J_a ȧ``."""
        return self.evaluate(q, a, to_link=to_link, parameters=True).J_a


def point_jacobian(twists: np.ndarray, p) -> np.ndarray:
    """(3, k) velocity Jacobian of a world point ``p`` [m] rigidly attached to the moving frame.

    ``ṗ = ω × p + dual`` for each twist column (see :class:`ChainKinematics`). For a point on an
    intermediate frame, evaluate the chain with ``to_link`` or zero the later columns.
    """
    p = np.asarray(p, dtype=np.float64)
    w, v = twists[:3], twists[3:]
    return np.stack(
        (w[1] * p[2] - w[2] * p[1] + v[0], w[2] * p[0] - w[0] * p[2] + v[1], w[0] * p[1] - w[1] * p[0] + v[2])
    )


def direction_jacobian(twists: np.ndarray, d) -> np.ndarray:
    """(3, k) Jacobian of a world direction ``d`` attached to the moving frame: ``ḋ = ω × d``."""
    d = np.asarray(d, dtype=np.float64)
    w = twists[:3]
    return np.stack((w[1] * d[2] - w[2] * d[1], w[2] * d[0] - w[0] * d[2], w[0] * d[1] - w[1] * d[0]))
