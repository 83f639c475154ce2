r"""Compiled (numba) kernels of the per-tick task terms: effector and axis Jacobians from twists,
the FoV cone cosine, and the task QP's cost.

The formulas are documented where they are used (:mod:`controller.kinematics.model`,
:mod:`controller.control.constraints.fov`, :mod:`controller.control.task`); these are their plain-loop
versions over small fixed arrays, so a tick does not pay numpy's per-call overhead dozens of
times. Cached on disk (``cache=True``) like :mod:`controller.kinematics._kernels`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from controller.kinematics._kernels import _qmul


@njit(cache=True)
def twist_point_jacobian(tw, p, col0, ncols):
    """(3, ncols) Jacobian of a world point p [m] moving with twist columns tw (6, k): ω × p + v,
    written to columns ``col0 .. col0 + k``, zero elsewhere."""
    k = tw.shape[1]
    J = np.zeros((3, ncols))
    for c in range(k):
        w0, w1, w2 = tw[0, c], tw[1, c], tw[2, c]
        J[0, col0 + c] = w1 * p[2] - w2 * p[1] + tw[3, c]
        J[1, col0 + c] = w2 * p[0] - w0 * p[2] + tw[4, c]
        J[2, col0 + c] = w0 * p[1] - w1 * p[0] + tw[5, c]
    return J


@njit(cache=True)
def twist_direction_jacobian(tw, d, col0, ncols):
    """(3, ncols) Jacobian of a world direction d rotating with twist columns tw (6, k): ω × d."""
    k = tw.shape[1]
    J = np.zeros((3, ncols))
    for c in range(k):
        w0, w1, w2 = tw[0, c], tw[1, c], tw[2, c]
        J[0, col0 + c] = w1 * d[2] - w2 * d[1]
        J[1, col0 + c] = w2 * d[0] - w0 * d[2]
        J[2, col0 + c] = w0 * d[1] - w1 * d[0]
    return J


@njit(cache=True)
def cone_cosine(v, J_v, l, J_l):
    """``c = <v,l>/‖v‖`` and its Jacobian (k,): ``(lᵀJ_v + vᵀJ_l)/‖v‖ − <v,l> vᵀJ_v/‖v‖³``."""
    nv = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    vl = v[0] * l[0] + v[1] * l[1] + v[2] * l[2]
    k = J_v.shape[1]
    J_c = np.empty(k)
    s = vl / nv**3
    for c in range(k):
        lJv = l[0] * J_v[0, c] + l[1] * J_v[1, c] + l[2] * J_v[2, c]
        vJl = v[0] * J_l[0, c] + v[1] * J_l[1, c] + v[2] * J_l[2, c]
        vJv = v[0] * J_v[0, c] + v[1] * J_v[1, c] + v[2] * J_v[2, c]
        J_c[c] = (lJv + vJl) / nv - s * vJv
    return vl / nv, J_c


@njit(cache=True)
def task_objective(t1, J_t1, r1, J_r1, t2, J_t2, t1_d, r1_d, t1_dot, t2_d, t2_dot, eta, w_t1, w_r1, w2, lam2_1, lam2_2):
    """(H (16, 16), g (16,)) of ``½ zᵀHz + gᵀz`` for the task cost of :mod:`controller.control.task`.

    Args:
        t1, J_t1 (3, 8): R1 tip and its joint Jacobian; r1 (4,), J_r1 (4, 8): R1 rotation and its
            Jacobian; t2, J_t2 (3, 8): R2 optical centre and its Jacobian.
        t1_d, r1_d, t1_dot, t2_d, t2_dot: targets and feed-forwards.
        eta: η_q [1/s]; w_t1 = βα, w_r1 = β(1−α), w2 = 1−β; lam2_1 = βλ², lam2_2 = (1−β)λ².
    """
    # switching rotation error e = r̂* r_d ∓ 1 and N_r = H⁻(r_d) C4 J_r (column j: conj(J_r[:, j]) r_d)
    e0, e1, e2, e3 = _qmul(r1[0], -r1[1], -r1[2], -r1[3], r1_d[0], r1_d[1], r1_d[2], r1_d[3])
    e0 += -1.0 if e0 > 0 else 1.0
    N = np.empty((4, 8))
    for j in range(8):
        n0, n1, n2, n3 = _qmul(J_r1[0, j], -J_r1[1, j], -J_r1[2, j], -J_r1[3, j], r1_d[0], r1_d[1], r1_d[2], r1_d[3])
        N[0, j], N[1, j], N[2, j], N[3, j] = n0, n1, n2, n3
    er = (eta * e0, eta * e1, eta * e2, eta * e3)
    H = np.zeros((16, 16))
    g = np.zeros(16)
    et1 = np.empty(3)
    et2 = np.empty(3)
    for r in range(3):
        et1[r] = eta * (t1[r] - t1_d[r]) - t1_dot[r]
        et2[r] = eta * (t2[r] - t2_d[r]) - t2_dot[r]
    for i in range(8):
        for j in range(i, 8):
            s1 = J_t1[0, i] * J_t1[0, j] + J_t1[1, i] * J_t1[1, j] + J_t1[2, i] * J_t1[2, j]
            sr = N[0, i] * N[0, j] + N[1, i] * N[1, j] + N[2, i] * N[2, j] + N[3, i] * N[3, j]
            s2 = J_t2[0, i] * J_t2[0, j] + J_t2[1, i] * J_t2[1, j] + J_t2[2, i] * J_t2[2, j]
            h1 = 2.0 * (w_t1 * s1 + w_r1 * sr)
            h2 = 2.0 * w2 * s2
            H[i, j] = h1
            H[j, i] = h1
            H[8 + i, 8 + j] = h2
            H[8 + j, 8 + i] = h2
        H[i, i] += 2.0 * lam2_1
        H[8 + i, 8 + i] += 2.0 * lam2_2
        g1 = w_t1 * (J_t1[0, i] * et1[0] + J_t1[1, i] * et1[1] + J_t1[2, i] * et1[2])
        g1 += w_r1 * (N[0, i] * er[0] + N[1, i] * er[1] + N[2, i] * er[2] + N[3, i] * er[3])
        g[i] = 2.0 * g1
        g[8 + i] = 2.0 * w2 * (J_t2[0, i] * et2[0] + J_t2[1, i] * et2[1] + J_t2[2, i] * et2[2])
    return H, g


@njit(cache=True)
def all_finite(H, g, C, u):
    """True when every entry of the QP data H (n, n), g (n,), C (m, n), u (m,) is finite."""
    s = 0.0
    for i in range(H.shape[0]):
        for j in range(H.shape[1]):
            s += H[i, j]
    for i in range(C.shape[0]):
        for j in range(C.shape[1]):
            s += C[i, j]
    for i in range(g.size):
        s += g[i]
    for i in range(u.size):
        s += u[i]
    return math.isfinite(s)


@njit(cache=True)
def focus_rows(v, J_v, D_min, D_max):
    """Squared distance ``D = ‖v‖²`` [m²] as the pair ``h = (D − D_min, D_max − D)`` (2,) and its
    Jacobian (2, k) from ``J_D = 2 vᵀ J_v``."""
    k = J_v.shape[1]
    D = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
    h = np.empty(2)
    h[0], h[1] = D - D_min, D_max - D
    J = np.empty((2, k))
    for c in range(k):
        jd = 2.0 * (v[0] * J_v[0, c] + v[1] * J_v[1, c] + v[2] * J_v[2, c])
        J[0, c] = jd
        J[1, c] = -jd
    return h, J
