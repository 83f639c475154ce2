r"""Serial DH chains with the 6 + 4n + 6 parameter vector: fkm, pose and parameter Jacobians.

Parameter vector ``a`` (ARCHITECTURE.md, the layout of Marinho & Adorno 2022):
``[x_b, y_b, z_b, α_b, β_b, γ_b,  (θ_i, d_i, a_i, α_i) for i = 1..n,  x_e, y_e, z_e, α_e, β_e, γ_e]``
(metres and radians). Base and effector poses are ``t · r_x(α) r_y(β) r_z(γ)``; link i is the standard
DH transform ``Rz(θ̄_i) Tz(d̄_i) Tx(a_i) Rx(α_i)`` with ``θ̄ = θ + q`` (revolute) or ``d̄ = d + q``
(prismatic). So ``x = base · x_1 ⋯ x_n · effector``.

Every derivative of the pose with respect to a joint or a parameter has the form
``∂x/∂s = ½ Ad(x_pre, w) x`` for a pure dual quaternion ``w`` (a unit rotation axis, or ε times a unit
translation direction) in some intermediate frame ``x_pre``. ``Ad(x_pre, w)`` is a world-frame
Plücker line (or a pure dual direction), so all columns come out of one batched computation:
``J = ½ haminus8(x) L`` with L (8 × k) the stacked lines. The joint Jacobian is a column subset of
the parameter Jacobian (θ columns for revolute joints, d columns for prismatic).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from controller import dq

__all__ = ["DHChain", "ChainKinematics", "direction_jacobian", "point_jacobian", "pose_from_xyz_rpy"]

# index maps that build small structured matrices in one fancy-indexing call
_HM_IDX = np.array([[0, 1, 2, 3], [1, 0, 3, 2], [2, 3, 0, 1], [3, 2, 1, 0]])
_HM_SIGN = np.array([[1.0, -1, -1, -1], [1, 1, 1, -1], [1, -1, 1, 1], [1, 1, -1, 1]])  # haminus4
_H8_IDX = np.full((8, 8), 8)
_H8_IDX[:4, :4] = _HM_IDX
_H8_IDX[4:, 4:] = _HM_IDX
_H8_IDX[4:, :4] = _HM_IDX + 4
_H8_SIGN = np.zeros((8, 8))
_H8_SIGN[:4, :4] = _H8_SIGN[4:, 4:] = _H8_SIGN[4:, :4] = _HM_SIGN
_H8_SIGN_HALF = 0.5 * _H8_SIGN
_H8_IDX6 = _H8_IDX[:, [1, 2, 3, 5, 6, 7]]  # columns of haminus8 that meet pure lines
_H8_SIGN6 = _H8_SIGN_HALF[:, [1, 2, 3, 5, 6, 7]]
_EYE3 = np.eye(3)
_ZERO13 = np.zeros((1, 3))
_ZERO33 = np.zeros((3, 3))
_SK_IDX = np.array([[0, 2, 1], [2, 0, 0], [1, 0, 0]])  # skew(p) gathered from p
_SK_SIGN = np.array([[0.0, -1.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 1.0, 0.0]])
# rotation matrix (row-major, 9) = (r rᵀ).ravel() @ _Q2R for a unit quaternion r = (w, x, y, z)
_Q2R = np.zeros((16, 9))
for _entry, _terms in enumerate([
    [(0, 0, 1), (1, 1, 1), (2, 2, -1), (3, 3, -1)], [(1, 2, 2), (0, 3, -2)], [(1, 3, 2), (0, 2, 2)],
    [(1, 2, 2), (0, 3, 2)], [(0, 0, 1), (1, 1, -1), (2, 2, 1), (3, 3, -1)], [(2, 3, 2), (0, 1, -2)],
    [(1, 3, 2), (0, 2, -2)], [(2, 3, 2), (0, 1, 2)], [(0, 0, 1), (1, 1, -1), (2, 2, -1), (3, 3, 1)],
]):
    for _i, _j, _c in _terms:
        _Q2R[4 * _i + _j, _entry] += _c


def _angle_maps(n: int, rev: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Affine map ``V = V_a a + V_q q + V_c`` giving the pre-cosine vector of :meth:`DHChain.evaluate`.

    Blocks of n: θ̄, α, θ̄/2, α/2, θ̄ − π/2, α − π/2, θ̄/2 − π/2, α/2 − π/2, a, d̄; then 0, 1.
    """
    p = 6 + 4 * n
    k = np.arange(n)
    th, d, a, al = 6 + 4 * k, 7 + 4 * k, 8 + 4 * k, 9 + 4 * k
    V_a = np.zeros((10 * n + 2, p + 6))
    V_q = np.zeros((10 * n + 2, n))
    V_c = np.zeros(10 * n + 2)
    for blk, (col, scale) in enumerate([(th, 1.0), (al, 1.0), (th, 0.5), (al, 0.5)] * 2):
        rows = blk * n + k
        V_a[rows, col] = scale
        if col is th:
            V_q[rows, k] = scale * rev
        if blk >= 4:
            V_c[rows] = -np.pi / 2
    V_a[8 * n + k, a] = 1.0
    V_a[9 * n + k, d] = 1.0
    V_q[9 * n + k, k] = 1.0 - rev
    V_c[-1] = 1.0
    return V_a, V_q, V_c


def _column_rows(n: int) -> np.ndarray:
    """(p, 2) rows of the line pool giving (direction, moment) of every parameter's column.

    Pool rows: 0 zero; dirs = [z_{i-1} (n), x_i (n), base axes (3), effector axes (3)]; I3;
    effector translation directions (3); moments p × dir for every dir row (same order).
    """
    d0 = 1
    z_pre, x_post = d0 + np.arange(n), d0 + n + np.arange(n)
    b_ax, e_ax = d0 + 2 * n + np.arange(3), d0 + 2 * n + 3 + np.arange(3)
    eye = d0 + 2 * n + 6 + np.arange(3)
    e_dir = eye + 3
    m0 = e_dir[-1] + 1 - d0  # moment row of dir row k is m0 + k
    rows = np.zeros((6 + 4 * n + 6, 2), dtype=int)
    rows[0:3, 1] = eye
    rows[3:6, 0], rows[3:6, 1] = b_ax, m0 + b_ax
    li = 6 + 4 * np.arange(n)
    rows[li, 0], rows[li, 1] = z_pre, m0 + z_pre  # θ: joint axis line
    rows[li + 1, 1] = z_pre  # d: translation along z_{i-1}
    rows[li + 2, 1] = x_post  # a: translation along x_i
    rows[li + 3, 0], rows[li + 3, 1] = x_post, m0 + x_post  # α: line of x_i
    rows[-6:-3, 1] = e_dir
    rows[-3:, 0], rows[-3:, 1] = e_ax, m0 + e_ax
    return rows


def _link_index_maps(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gather indices (ia, ib) and signs, shape (n, 16), so that ``V[ia] * V[ib] * sign`` holds
    per link ``[Rz(θ̄)Rx(α) (9, row-major), a cθ̄, a sθ̄, d̄, quaternion of Rz(θ̄)Rx(α) (4)]``.

    V is ``[cos(θ̄), cos(α), cos(θ̄/2), cos(α/2), sin(θ̄), sin(α), sin(θ̄/2), sin(α/2), a, d̄, 0, 1]``
    (each block of n entries, then the two constants).
    """
    k = np.arange(n)
    c = lambda blk: blk * n + k  # noqa: E731  (index of block `blk` for every link)
    ct, ca, ch, cah, st, sa, sh, sah, aa, dd = (c(b) for b in range(10))
    zero, one = np.full(n, 10 * n), np.full(n, 10 * n + 1)
    pairs = [
        (ct, one, 1), (st, ca, -1), (st, sa, 1),
        (st, one, 1), (ct, ca, 1), (ct, sa, -1),
        (zero, one, 1), (sa, one, 1), (ca, one, 1),
        (aa, ct, 1), (aa, st, 1), (dd, one, 1),
        (ch, cah, 1), (ch, sah, 1), (sh, sah, 1), (sh, cah, 1),
    ]
    ia = np.stack([p[0] for p in pairs], axis=1)
    ib = np.stack([p[1] for p in pairs], axis=1)
    sg = np.array([float(p[2]) for p in pairs])
    return ia, ib, sg
_CR1 = np.array([1, 2, 0])
_CR2 = np.array([2, 0, 1])


def _qmul_list(a: list, b: list) -> list:
    """Hamilton product of two quaternions given as Python sequences (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]


def _half_tr(t: list, r: list) -> list:
    """Dual part ½ t r of a pose, t a 3-vector and r a quaternion (Python sequences)."""
    tx, ty, tz = t
    rw, rx, ry, rz = r
    return [
        0.5 * (-tx * rx - ty * ry - tz * rz),
        0.5 * (tx * rw + ty * rz - tz * ry),
        0.5 * (-tx * rz + ty * rw + tz * rx),
        0.5 * (tx * ry - ty * rx + tz * rw),
    ]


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


def _frame_axes(al: float, be: float) -> tuple[tuple, tuple]:
    """Axes of the β and γ rotations of r_x(α) r_y(β) r_z(γ), in the parent frame."""
    ca, sa, cb, sb = math.cos(al), math.sin(al), math.cos(be), math.sin(be)
    return (0.0, ca, sa), (sb, -cb * sa, ca * cb)


class ChainKinematics(NamedTuple):
    """Everything one evaluation of a chain gives, at one ``(q, a)``.

    Attributes:
        x: effector pose, (8,).
        J_x: pose Jacobian ``vec8(ẋ) = J_x q̇``, (8, n).
        J_a: parameter Jacobian ``vec8(ẋ) = J_a ȧ``, (8, p), or None if not asked for.
        frames_R: rotation matrices of base and frames 1..n, (n+1, 3, 3).
        frames_p: origins of base and frames 1..n [m], (n+1, 3).
        twists: (6, k) world-frame twist of each column (k = p with parameters, else n): rows 0–2
            the angular part ω, rows 3–5 the dual part ṫ − ω × t, so that a point p fixed to the
            moving frame has ṗ = ω × p + dual, and ``J = ½ haminus8(x) [0, ω, 0, dual]``.
        t: translation of ``x`` (3,) [m]; R_x: rotation matrix of ``x`` (3, 3).
    """

    x: np.ndarray
    J_x: np.ndarray
    J_a: np.ndarray | None
    frames_R: np.ndarray
    frames_p: np.ndarray
    twists: np.ndarray
    t: np.ndarray
    R_x: np.ndarray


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
        for name, v in zip(("theta", "d", "a", "alpha", "joint_types"), (*cols, jt)):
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
        self._rev_f = self._revolute.astype(np.float64)
        self._pri_f = 1.0 - self._rev_f
        self._link_idx = 6 + 4 * np.arange(n)
        self._all_cols = np.arange(self.p)
        self._rows = _column_rows(n)
        self._rows_joint = self._rows[self.joint_columns]
        self._maps = _link_index_maps(n)
        self._V_a, self._V_q, self._V_c = _angle_maps(n, self._rev_f)
        # point of each direction row: frame i-1 origin for z_{i-1}, frame i for x_i, base, pose
        self._pts_idx = np.concatenate((np.arange(n), 1 + np.arange(n), [0, 0, 0], [n + 1] * 3))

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
        """Pose, joint and (optionally) parameter Jacobians in one pass.

        Args:
            q: joint positions (n,) [rad or m].
            a: parameter vector (p,).
            to_link: 0-based frame index: pose of frame ``to_link`` (base included, effector not);
                Jacobian columns of later joints/parameters are zero. None = full chain + effector.
            parameters: also compute the (8, p) parameter Jacobian.
        """
        q, a = self._check(q, a)
        n = self.n
        if to_link is not None and not (0 <= int(to_link) < n):
            raise ValueError(f"to_link must be in [0, {n - 1}], got {to_link}")
        # V = [cos(θ̄, α, θ̄/2, α/2), sin(θ̄, α, θ̄/2, α/2), a, d̄, 0, 1] from one affine map of
        # (a, q) (sin x = cos(x − π/2)); every structured array below is a product of two gathers
        V = self._V_a @ a + self._V_q @ q + self._V_c
        np.cos(V[: 8 * n], out=V[: 8 * n])
        ia, ib, sg = self._maps
        prods = V[ia] * V[ib] * sg
        R_link = prods[:, :9].reshape(n, 3, 3)
        t_link = prods[:, 9:12]
        r_link = prods[:, 12:16]
        b = a[:6]
        e = a[6 + 4 * n :]
        # quaternion chain r_b r_1 ... r_n (continuous sign), then all rotation matrices at once
        bl = b.tolist()
        r = _quat_xyz(bl[3], bl[4], bl[5])
        chain = [r]
        for r_l in r_link.tolist():  # Python floats: cheaper than 4x4 products for 4-vectors
            r = _qmul_list(r, r_l)
            chain.append(r)
        rf = np.array(chain)
        R = ((rf[:, :, None] * rf[:, None, :]).reshape(n + 1, 16) @ _Q2R).reshape(n + 1, 3, 3)
        p_frames = np.empty((n + 1, 3))
        p_frames[0] = b[:3]
        np.cumsum(np.matmul(R[:-1], t_link[:, :, None])[:, :, 0], axis=0, out=p_frames[1:])
        p_frames[1:] += b[:3]

        last = n if to_link is None else int(to_link) + 1
        R_last = R[last]
        pe = np.empty((n + 2, 3))  # frame origins, then the pose's own translation
        pe[: n + 1] = p_frames
        if to_link is None:
            el = e.tolist()
            r = _qmul_list(rf[n].tolist(), _quat_xyz(el[3], el[4], el[5]))
            pe[n + 1] = p_frames[n] + R_last @ e[:3]
            ax_e, ay_e = _frame_axes(el[3], el[4])
            E_dirs = R_last.T  # rows: columns of R_n (effector translation directions)
            E_axes = np.array(((1.0, 0.0, 0.0), ax_e, ay_e)) @ E_dirs
        else:
            r = rf[last].tolist()
            pe[n + 1] = p_frames[last]
            E_dirs = E_axes = _ZERO33
        x9 = np.zeros(9)  # x with a trailing 0 for the haminus8 gather
        x9[:8] = r + _half_tr(pe[n + 1].tolist(), r)
        x = x9[:8].copy()

        # Every column is ½ haminus8(x) [0, l, 0, m] for a line (l, m): gather (l, m) from a pool of
        # directions and moments (see _column_rows), then one (8, 6) @ (6, k) product.
        ax_b, ay_b = _frame_axes(bl[3], bl[4])
        dirs = np.concatenate((R[:-1, :, 2], R[1:, :, 0], ((1.0, 0.0, 0.0), ax_b, ay_b), E_axes))
        pts = pe[self._pts_idx]
        moments = (pts[:, _SK_IDX] * _SK_SIGN) @ dirs[:, :, None]  # p × l via skew(p) l
        pool = np.concatenate((_ZERO13, dirs, _EYE3, E_dirs, moments[:, :, 0]))
        rows = self._rows if parameters else self._rows_joint
        L6 = pool[rows].reshape(rows.shape[0], 6).T
        if to_link is not None:
            cols = self._all_cols if parameters else self.joint_columns
            L6[:, cols >= 6 + 4 * last] = 0.0  # later links and the effector do not move frame to_link
        J = (x9[_H8_IDX6] * _H8_SIGN6) @ L6
        R_x = (np.multiply.outer(x[:4], x[:4]).reshape(16) @ _Q2R).reshape(3, 3)
        t_x = pe[n + 1]
        if parameters:
            return ChainKinematics(x, J[:, self.joint_columns], J, R, p_frames, L6, t_x, R_x)
        return ChainKinematics(x, J, None, R, p_frames, L6, t_x, R_x)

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
