r"""Dual-quaternion algebra on numpy arrays, in DQ Robotics' ``vec8`` order.

A dual quaternion ``x = P(x) + ε D(x)`` is stored as ``[w, x, y, z, w', x', y', z']``; a quaternion
as ``[w, x, y, z]`` (scalar first). A unit dual quaternion ``x = r + ½ ε t r`` is a pose with
rotation ``r`` and translation ``t`` (a pure quaternion, metres).

Every function accepts array-likes and broadcasts over leading axes (``(..., 8)`` or ``(..., 4)``),
so a batch of poses costs one numpy call. Names follow DQ Robotics: ``P``, ``D``, ``conj``,
``translation``, ``rotation``, ``Ad``, ``hamiplus8``, ``haminus8``, ``C8``, ``log``, ``exp``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]

__all__ = [
    "C4", "C8", "D", "P", "Ad", "Re", "Im", "conj", "cross", "dot", "dq", "exp", "from_rt", "hamiplus4",
    "hamiplus8", "haminus4", "haminus8", "inv", "is_unit", "log", "mul", "norm", "normalize", "pure",
    "qconj", "qmul", "rotation", "rotation_matrix", "from_rotation_matrix", "translation", "vec3", "ONE", "I", "J", "K",
    "E_I", "E_J", "E_K",
]

ONE = np.array([1.0, 0, 0, 0, 0, 0, 0, 0])
I = np.array([0, 1.0, 0, 0, 0, 0, 0, 0])
J = np.array([0, 0, 1.0, 0, 0, 0, 0, 0])
K = np.array([0, 0, 0, 1.0, 0, 0, 0, 0])
E_I = np.array([0, 0, 0, 0, 0, 1.0, 0, 0])
E_J = np.array([0, 0, 0, 0, 0, 0, 1.0, 0])
E_K = np.array([0, 0, 0, 0, 0, 0, 0, 1.0])

C4 = np.diag([1.0, -1.0, -1.0, -1.0])
C4.setflags(write=False)
C8 = np.diag([1.0, -1.0, -1.0, -1.0, 1.0, -1.0, -1.0, -1.0])
C8.setflags(write=False)


def _as(x, last: int, name: str) -> Array:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != last:
        raise ValueError(f"{name} must have shape (..., {last}), got {a.shape}")
    return a


def dq(x) -> Array:
    """Validate and return ``x`` as a float array of shape (..., 8)."""
    return _as(x, 8, "x")


_HM_IDX = np.array([[0, 1, 2, 3], [1, 0, 3, 2], [2, 3, 0, 1], [3, 2, 1, 0]])
_HP_SIGN = np.array([[1.0, -1, -1, -1], [1, 1, -1, 1], [1, 1, 1, -1], [1, -1, 1, 1]])
_HM_SIGN = np.array([[1.0, -1, -1, -1], [1, 1, 1, -1], [1, -1, 1, 1], [1, 1, -1, 1]])


def qmul(a, b) -> Array:
    """Hamilton product of quaternions, shape (..., 4)."""
    a = _as(a, 4, "a")
    b = _as(b, 4, "b")
    if a.ndim == 1 and b.ndim == 1:  # fast path for single quaternions
        return (a[_HM_IDX] * _HP_SIGN) @ b
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def qconj(r) -> Array:
    """Quaternion conjugate, shape (..., 4)."""
    return _as(r, 4, "r") * np.array([1.0, -1.0, -1.0, -1.0])


def P(x) -> Array:
    """Primary part, shape (..., 4)."""
    return dq(x)[..., :4]


def D(x) -> Array:
    """Dual part, shape (..., 4)."""
    return dq(x)[..., 4:]


def Re(x) -> Array:
    """Real part: keeps the scalar of the primary and dual parts."""
    return dq(x) * np.array([1.0, 0, 0, 0, 1.0, 0, 0, 0])


def Im(x) -> Array:
    """Imaginary part: drops the scalar of the primary and dual parts."""
    return dq(x) * np.array([0.0, 1, 1, 1, 0, 1, 1, 1])


def pure(v_primary, v_dual=None) -> Array:
    """Pure dual quaternion from 3-vectors: ``v_primary + ε v_dual``; shape (..., 8)."""
    p = _as(v_primary, 3, "v_primary")
    d = np.zeros_like(p) if v_dual is None else _as(v_dual, 3, "v_dual")
    z = np.zeros(p.shape[:-1] + (1,))
    return np.concatenate([z, p, z, d], axis=-1)


def mul(a, b) -> Array:
    """Dual-quaternion product ``a b``, shape (..., 8)."""
    a = dq(a)
    b = dq(b)
    pa, da, pb, db = a[..., :4], a[..., 4:], b[..., :4], b[..., 4:]
    return np.concatenate([qmul(pa, pb), qmul(pa, db) + qmul(da, pb)], axis=-1)


def conj(x) -> Array:
    """Conjugate ``x* = P(x)* + ε D(x)*`` (for unit x, its inverse)."""
    return dq(x) * C8.diagonal()


def norm(x) -> Array:
    """Dual-quaternion norm ``sqrt(x* x)``, returned as a dual quaternion (..., 8)."""
    x = dq(x)
    p, d = x[..., :4], x[..., 4:]
    n_p = np.linalg.norm(p, axis=-1)
    if np.any(n_p == 0):
        raise ValueError("norm of a dual quaternion with zero primary part is undefined")
    out = np.zeros(x.shape)
    out[..., 0] = n_p
    out[..., 4] = np.sum(p * d, axis=-1) / n_p
    return out


def inv(x) -> Array:
    """Inverse ``x⁻¹`` so that ``x x⁻¹ = 1``; raises ValueError if P(x) = 0."""
    x = dq(x)
    p, d = x[..., :4], x[..., 4:]
    pp = np.sum(p * p, axis=-1, keepdims=True)
    if np.any(pp == 0):
        raise ValueError("x has a zero primary part and no inverse")
    p_inv = qconj(p) / pp
    d_inv = -qmul(qmul(p_inv, d), p_inv)
    return np.concatenate([p_inv, d_inv], axis=-1)


def normalize(x) -> Array:
    """Closest unit dual quaternion: ``x ‖x‖⁻¹`` with the dual-number norm."""
    x = dq(x)
    p, d = x[..., :4], x[..., 4:]
    n_p = np.linalg.norm(p, axis=-1, keepdims=True)
    if np.any(n_p == 0):
        raise ValueError("cannot normalize a dual quaternion with zero primary part")
    p_u = p / n_p
    d_u = d / n_p
    d_u = d_u - p_u * np.sum(p_u * d_u, axis=-1, keepdims=True)
    return np.concatenate([p_u, d_u], axis=-1)


def is_unit(x, tol: float = 1e-9) -> bool:
    """True when ``x`` is a unit dual quaternion to ``tol``."""
    x = dq(x)
    p, d = x[..., :4], x[..., 4:]
    return bool(
        np.all(np.abs(np.sum(p * p, axis=-1) - 1.0) < tol) and np.all(np.abs(np.sum(p * d, axis=-1)) < tol)
    )


def rotation(x) -> Array:
    """Rotation (unit quaternion) of a unit dual quaternion, shape (..., 4)."""
    return P(x)


def translation(x) -> Array:
    """Translation of a unit dual quaternion as a pure quaternion ``2 D(x) P(x)*``, shape (..., 4)."""
    x = dq(x)
    return 2.0 * qmul(x[..., 4:], qconj(x[..., :4]))


def vec3(t) -> Array:
    """Imaginary part of a (pure) quaternion as a 3-vector."""
    return _as(t, 4, "t")[..., 1:]


def from_rt(r, t) -> Array:
    """Pose ``r + ½ ε t r`` from a unit quaternion (..., 4) and a translation (..., 3) or (..., 4) [m]."""
    r = _as(r, 4, "r")
    t = np.asarray(t, dtype=np.float64)
    if t.shape[-1] == 3:
        t = np.concatenate([np.zeros(t.shape[:-1] + (1,)), t], axis=-1)
    t = _as(t, 4, "t")
    return np.concatenate(np.broadcast_arrays(r, 0.5 * qmul(t, r)), axis=-1)


def Ad(x, y) -> Array:
    """Adjoint ``x y x*`` (rotates and translates lines, points as dual quaternions)."""
    return mul(mul(x, y), conj(x))


def dot(a, b) -> Array:
    """Dot product of pure (dual) quaternions, ``-(ab + ba)/2``; shape (..., 8) or (..., 4)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape[-1] == 4:
        return -0.5 * (qmul(a, b) + qmul(b, a))
    return -0.5 * (mul(a, b) + mul(b, a))


def cross(a, b) -> Array:
    """Cross product of pure (dual) quaternions, ``(ab − ba)/2``; shape (..., 8) or (..., 4)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape[-1] == 4:
        return 0.5 * (qmul(a, b) - qmul(b, a))
    return 0.5 * (mul(a, b) - mul(b, a))


def hamiplus4(a) -> Array:
    """Matrix with ``vec4(a b) = hamiplus4(a) vec4(b)``, shape (..., 4, 4)."""
    a = _as(a, 4, "a")
    if a.ndim == 1:
        return a[_HM_IDX] * _HP_SIGN
    w, x, y, z = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    return np.stack(
        [
            np.stack([w, -x, -y, -z], -1),
            np.stack([x, w, -z, y], -1),
            np.stack([y, z, w, -x], -1),
            np.stack([z, -y, x, w], -1),
        ],
        axis=-2,
    )


def haminus4(a) -> Array:
    """Matrix with ``vec4(b a) = haminus4(a) vec4(b)``, shape (..., 4, 4)."""
    a = _as(a, 4, "a")
    if a.ndim == 1:
        return a[_HM_IDX] * _HM_SIGN
    w, x, y, z = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    return np.stack(
        [
            np.stack([w, -x, -y, -z], -1),
            np.stack([x, w, z, -y], -1),
            np.stack([y, -z, w, x], -1),
            np.stack([z, y, -x, w], -1),
        ],
        axis=-2,
    )


def _block8(H_p: Array, H_d: Array) -> Array:
    out = np.zeros(H_p.shape[:-2] + (8, 8))
    out[..., :4, :4] = H_p
    out[..., 4:, 4:] = H_p
    out[..., 4:, :4] = H_d
    return out


def hamiplus8(a) -> Array:
    """Matrix with ``vec8(a b) = hamiplus8(a) vec8(b)``, shape (..., 8, 8)."""
    a = dq(a)
    return _block8(hamiplus4(a[..., :4]), hamiplus4(a[..., 4:]))


def haminus8(a) -> Array:
    """Matrix with ``vec8(b a) = haminus8(a) vec8(b)``, shape (..., 8, 8)."""
    a = dq(a)
    return _block8(haminus4(a[..., :4]), haminus4(a[..., 4:]))


def rotation_matrix(r) -> Array:
    """3×3 rotation matrix of unit quaternion(s) ``r``, shape (..., 3, 3)."""
    r = _as(r, 4, "r")
    w, x, y, z = r[..., 0], r[..., 1], r[..., 2], r[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def from_rotation_matrix(R) -> Array:
    """Unit quaternion(s) (..., 4) of rotation matrices (..., 3, 3) (Shepperd's method; w ≥ 0)."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"R must have shape (..., 3, 3), got {R.shape}")
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    cand = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    k = np.argmax(cand, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(cand, k[..., None], -1)[..., 0], 1e-300))
    q = np.zeros(R.shape[:-2] + (4,))
    d21, d02, d10 = R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]
    s21, s02, s10 = R[..., 2, 1] + R[..., 1, 2], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 0] + R[..., 0, 1]
    rows = [np.stack([s * s, d21, d02, d10], -1), np.stack([d21, s * s, s10, s02], -1),
            np.stack([d02, s10, s * s, s21], -1), np.stack([d10, s02, s21, s * s], -1)]
    for i in range(4):
        q = np.where((k == i)[..., None], rows[i], q)
    q = q / (2 * s[..., None])
    return q * np.where(q[..., :1] < 0, -1.0, 1.0)


def log(x) -> Array:
    """Logarithm of a unit dual quaternion: ``½ φ n + ε ½ t`` (DQ Robotics' definition)."""
    x = dq(x)
    r = x[..., :4]
    s = np.linalg.norm(r[..., 1:], axis=-1)
    phi = 2.0 * np.arctan2(s, r[..., 0])  # rotation angle in [0, 2π)
    # axis·(φ/2) with a safe limit at φ → 0: (φ/2)/sin(φ/2) → 1
    half = 0.5 * phi
    scale = np.where(s > 1e-12, half / np.where(s > 1e-12, s, 1.0), 1.0)
    out = np.zeros(x.shape)
    out[..., 1:4] = r[..., 1:] * scale[..., None]
    out[..., 4:] = 0.5 * translation(x)
    return out


def exp(h) -> Array:
    """Exponential of a pure dual quaternion ``h``: ``exp(P h) + ε D(h) exp(P h)``."""
    h = dq(h)
    v = h[..., 1:4]
    phi = np.linalg.norm(v, axis=-1)
    sinc = np.where(phi > 1e-12, np.sin(phi) / np.where(phi > 1e-12, phi, 1.0), 1.0 - phi**2 / 6.0)
    prim = np.concatenate([np.cos(phi)[..., None], v * sinc[..., None]], axis=-1)
    return np.concatenate([prim, qmul(h[..., 4:], prim)], axis=-1)
