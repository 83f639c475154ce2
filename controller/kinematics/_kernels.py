r"""Compiled (numba) kernels of the chain kinematics and the point Jacobians.

These are the hot loops of :mod:`controller.kinematics.chain` and :mod:`controller.kinematics.model`; the formulas
are documented there. Everything is plain loops over small fixed arrays, compiled once and cached
on disk (``cache=True``), so a 250 Hz tick spends microseconds, not milliseconds, in kinematics.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, fastmath=False)
def _qmul(a0, a1, a2, a3, b0, b1, b2, b3):
    return (
        a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
        a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
        a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
        a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
    )


@njit(cache=True)
def _xyz(al, be, ga, R):
    """Fill R with r_x(α) r_y(β) r_z(γ); return its quaternion."""
    ca, sa, cb, sb, cg, sg = math.cos(al), math.sin(al), math.cos(be), math.sin(be), math.cos(ga), math.sin(ga)
    R[0, 0] = cb * cg
    R[0, 1] = -cb * sg
    R[0, 2] = sb
    R[1, 0] = ca * sg + sa * sb * cg
    R[1, 1] = ca * cg - sa * sb * sg
    R[1, 2] = -sa * cb
    R[2, 0] = sa * sg - ca * sb * cg
    R[2, 1] = sa * cg + ca * sb * sg
    R[2, 2] = ca * cb
    h0, h1 = math.cos(al / 2), math.sin(al / 2)
    k0, k1 = math.cos(be / 2), math.sin(be / 2)
    w, x, y, z = h0 * k0, h1 * k0, h0 * k1, h1 * k1
    m0, m1 = math.cos(ga / 2), math.sin(ga / 2)
    return w * m0 - z * m1, x * m0 + y * m1, y * m0 - x * m1, z * m0 + w * m1


@njit(cache=True)
def _set_line(L, c, w0, w1, w2, d0, d1, d2):
    L[0, c] = w0
    L[1, c] = w1
    L[2, c] = w2
    L[3, c] = d0
    L[4, c] = d1
    L[5, c] = d2


@njit(cache=True)
def _set_rot_line(L, c, w0, w1, w2, p):
    """Rotation about the axis w through p: (ω, p × ω)."""
    _set_line(L, c, w0, w1, w2, p[1] * w2 - p[2] * w1, p[2] * w0 - p[0] * w2, p[0] * w1 - p[1] * w0)


@njit(cache=True)
def chain_eval(q, a, jt, jc, last, x, R, P, L, t, R_x, J, J_q, tw_q):
    """Kinematics of a DH chain at (q, a), written into the given arrays (a compiled kernel that returns
    nine arrays spends most of its time boxing them: 7 µs against 1 µs for writing into them).

    Args:
        q (n,), a (6+4n+6,), jt (n,) joint types (0 revolute, 1 prismatic), jc (n,) the parameter
        column of each joint, last: n for the full chain with effector, or k+1 for frame k (no effector).
    Outputs (float64, C order, any initial contents):
        x (8,), R = frames_R (n+1, 3, 3), P = frames_p (n+1, 3), L = twists (6, p), t (3,), R_x (3, 3),
        J = J_all (8, p), J_q (8, n) and tw_q = joint twists (6, n) (the joint columns of J_all and twists)
    """
    n = q.size
    p = 6 + 4 * n + 6
    r0, r1, r2, r3 = _xyz(a[3], a[4], a[5], R[0])
    P[0, 0], P[0, 1], P[0, 2] = a[0], a[1], a[2]
    Rl = np.empty((3, 3))
    for i in range(n):
        th = a[6 + 4 * i] + (q[i] if jt[i] == 0 else 0.0)
        d = a[7 + 4 * i] + (q[i] if jt[i] == 1 else 0.0)
        aa = a[8 + 4 * i]
        al = a[9 + 4 * i]
        ct, st, ca, sa = math.cos(th), math.sin(th), math.cos(al), math.sin(al)
        tl0, tl1, tl2 = aa * ct, aa * st, d
        Rl[0, 0], Rl[0, 1], Rl[0, 2] = ct, -st * ca, st * sa
        Rl[1, 0], Rl[1, 1], Rl[1, 2] = st, ct * ca, -ct * sa
        Rl[2, 0], Rl[2, 1], Rl[2, 2] = 0.0, sa, ca
        for r in range(3):
            P[i + 1, r] = P[i, r] + R[i, r, 0] * tl0 + R[i, r, 1] * tl1 + R[i, r, 2] * tl2
            for c in range(3):
                R[i + 1, r, c] = R[i, r, 0] * Rl[0, c] + R[i, r, 1] * Rl[1, c] + R[i, r, 2] * Rl[2, c]
        if i < last:
            h0, h1 = math.cos(th / 2), math.sin(th / 2)
            g0, g1 = math.cos(al / 2), math.sin(al / 2)
            r0, r1, r2, r3 = _qmul(r0, r1, r2, r3, h0 * g0, h0 * g1, h1 * g1, h1 * g0)
    L[:] = 0.0
    full = last == n
    if full:
        Re = np.empty((3, 3))
        e0, e1, e2, e3 = _xyz(a[p - 3], a[p - 2], a[p - 1], Re)
        r0, r1, r2, r3 = _qmul(r0, r1, r2, r3, e0, e1, e2, e3)
        for r in range(3):
            t[r] = P[n, r] + R[n, r, 0] * a[p - 6] + R[n, r, 1] * a[p - 5] + R[n, r, 2] * a[p - 4]
            for c in range(3):
                R_x[r, c] = R[n, r, 0] * Re[0, c] + R[n, r, 1] * Re[1, c] + R[n, r, 2] * Re[2, c]
    else:
        for r in range(3):
            t[r] = P[last, r]
            for c in range(3):
                R_x[r, c] = R[last, r, c]
    x[0], x[1], x[2], x[3] = r0, r1, r2, r3
    d0, d1, d2, d3 = _qmul(0.0, t[0], t[1], t[2], r0, r1, r2, r3)
    x[4], x[5], x[6], x[7] = 0.5 * d0, 0.5 * d1, 0.5 * d2, 0.5 * d3

    # twist of every parameter column: rows 0-2 ω, rows 3-5 dual (ṫ − ω × t)
    for k in range(3):
        _set_line(L, k, 0.0, 0.0, 0.0, 1.0 if k == 0 else 0.0, 1.0 if k == 1 else 0.0, 1.0 if k == 2 else 0.0)
    ca, sa, cb, sb = math.cos(a[3]), math.sin(a[3]), math.cos(a[4]), math.sin(a[4])
    pb = P[0]
    _set_rot_line(L, 3, 1.0, 0.0, 0.0, pb)
    _set_rot_line(L, 4, 0.0, ca, sa, pb)
    _set_rot_line(L, 5, sb, -cb * sa, ca * cb, pb)
    for i in range(min(last, n)):
        c = 6 + 4 * i
        z0, z1, z2 = R[i, 0, 2], R[i, 1, 2], R[i, 2, 2]
        x0, x1, x2 = R[i + 1, 0, 0], R[i + 1, 1, 0], R[i + 1, 2, 0]
        _set_rot_line(L, c, z0, z1, z2, P[i])
        _set_line(L, c + 1, 0.0, 0.0, 0.0, z0, z1, z2)
        _set_line(L, c + 2, 0.0, 0.0, 0.0, x0, x1, x2)
        _set_rot_line(L, c + 3, x0, x1, x2, P[i + 1])
    if full:
        ca, sa, cb, sb = math.cos(a[p - 3]), math.sin(a[p - 3]), math.cos(a[p - 2]), math.sin(a[p - 2])
        Rn = R[n]
        for k in range(3):
            _set_line(L, p - 6 + k, 0.0, 0.0, 0.0, Rn[0, k], Rn[1, k], Rn[2, k])
        ax = (1.0, 0.0, 0.0)
        ay = (0.0, ca, sa)
        az = (sb, -cb * sa, ca * cb)
        for k, v in enumerate((ax, ay, az)):
            w0 = Rn[0, 0] * v[0] + Rn[0, 1] * v[1] + Rn[0, 2] * v[2]
            w1 = Rn[1, 0] * v[0] + Rn[1, 1] * v[1] + Rn[1, 2] * v[2]
            w2 = Rn[2, 0] * v[0] + Rn[2, 1] * v[1] + Rn[2, 2] * v[2]
            _set_rot_line(L, p - 3 + k, w0, w1, w2, t)
    # J = ½ haminus8(x) [0; ω; 0; dual]: only the columns of haminus8 that meet pure parts
    w, xx, y, z = x[0], x[1], x[2], x[3]
    dw, dx, dy, dz = x[4], x[5], x[6], x[7]
    for c in range(p):
        o0, o1, o2, v0, v1, v2 = L[0, c], L[1, c], L[2, c], L[3, c], L[4, c], L[5, c]
        # vec4(b x_p) for pure b = (0, o): haminus4(x_p) columns 1..3
        J[0, c] = 0.5 * (-xx * o0 - y * o1 - z * o2)
        J[1, c] = 0.5 * (w * o0 + z * o1 - y * o2)
        J[2, c] = 0.5 * (-z * o0 + w * o1 + xx * o2)
        J[3, c] = 0.5 * (y * o0 - xx * o1 + w * o2)
        J[4, c] = 0.5 * ((-dx * o0 - dy * o1 - dz * o2) + (-xx * v0 - y * v1 - z * v2))
        J[5, c] = 0.5 * ((dw * o0 + dz * o1 - dy * o2) + (w * v0 + z * v1 - y * v2))
        J[6, c] = 0.5 * ((-dz * o0 + dw * o1 + dx * o2) + (-z * v0 + w * v1 + xx * v2))
        J[7, c] = 0.5 * ((dy * o0 - dx * o1 + dw * o2) + (y * v0 - xx * v1 + w * v2))
    for i in range(n):
        J_q[:, i] = J[:, jc[i]]
        tw_q[:, i] = L[:, jc[i]]


@njit(cache=True)
def points_kernel(frames_R, frames_p, t, R_x, tw, frames, offsets, col0, ncols_total, joint_cols):
    """Points on a branch and their velocity Jacobians.

    Args:
        tw: (6, k) twists of the columns (joint columns or all parameter columns).
        frames: (m,) frame index or −1 for the effector; offsets (m, 3).
        col0: first column of this branch in the output; ncols_total: output width (16 or 88).
        joint_cols: True when tw has joint columns (frame f moves with columns < f+1), else
            parameter columns (frame f moves with columns < 6 + 4 (f+1)).
    Returns:
        P (m, 3), J (m, 3, ncols_total)
    """
    m = frames.size
    k = tw.shape[1]
    Pout = np.empty((m, 3))
    J = np.zeros((m, 3, ncols_total))
    for j in range(m):
        f = frames[j]
        if f < 0:
            Rf = R_x
            o = t
            ncol = k
        else:
            Rf = frames_R[f + 1]
            o = frames_p[f + 1]
            ncol = f + 1 if joint_cols else 6 + 4 * (f + 1)
        p0 = o[0] + Rf[0, 0] * offsets[j, 0] + Rf[0, 1] * offsets[j, 1] + Rf[0, 2] * offsets[j, 2]
        p1 = o[1] + Rf[1, 0] * offsets[j, 0] + Rf[1, 1] * offsets[j, 1] + Rf[1, 2] * offsets[j, 2]
        p2 = o[2] + Rf[2, 0] * offsets[j, 0] + Rf[2, 1] * offsets[j, 1] + Rf[2, 2] * offsets[j, 2]
        Pout[j, 0], Pout[j, 1], Pout[j, 2] = p0, p1, p2
        for c in range(min(ncol, k)):
            w0, w1, w2 = tw[0, c], tw[1, c], tw[2, c]
            J[j, 0, col0 + c] = w1 * p2 - w2 * p1 + tw[3, c]
            J[j, 1, col0 + c] = w2 * p0 - w0 * p2 + tw[4, c]
            J[j, 2, col0 + c] = w0 * p1 - w1 * p0 + tw[5, c]
    return Pout, J


@njit(cache=True)
def _point_on(fR, fP, t, Rx, f, off):
    if f < 0:
        R, o = Rx, t
    else:
        R, o = fR[f + 1], fP[f + 1]
    p = np.empty(3)
    for r in range(3):
        p[r] = o[r] + R[r, 0] * off[0] + R[r, 1] * off[1] + R[r, 2] * off[2]
    return p


@njit(cache=True)
def _add_point_jac(J, row, col0, tw, ncol, p, c0, c1, c2):
    """J[row, col0 + c] += cᵀ (ω_c × p + v_c) for the first ``ncol`` twist columns."""
    for c in range(min(ncol, tw.shape[1])):
        w0, w1, w2 = tw[0, c], tw[1, c], tw[2, c]
        J[row, col0 + c] += (c0 * (w1 * p[2] - w2 * p[1] + tw[3, c]) + c1 * (w2 * p[0] - w0 * p[2] + tw[4, c])
                             + c2 * (w0 * p[1] - w1 * p[0] + tw[5, c]))


@njit(cache=True)
def collision_rows(kind, br_a, fr_a, off_a, fr_b, off_b, const, fR, fP, t, Rx, tw_q, tw_a, parameters):
    """VFI rows of the stage (plane / squared axis distance) and robot-robot (squared) families.

    Args:
        kind (m,): 0 plane above z = const, 1 squared distance to the z axis ≥ const,
            2 squared distance between point a (R1) and point b (R2) ≥ const.
        br_a (m,): branch of point a (kinds 0, 1); fr_*, off_*: frame index (−1 effector) and offset.
        fR, fP, t, Rx, tw_q, tw_a: per-branch tuples (chain frames, effector, joint and parameter twists).
    Returns:
        h (m,), J_q (m, 16), J_a (m, 88) (zeros when ``parameters`` is False)
    """
    m = kind.size
    h = np.empty(m)
    J_q = np.zeros((m, 16))
    J_a = np.zeros((m, 88))
    for j in range(m):
        ba = br_a[j] if kind[j] < 2 else 0
        pa = _point_on(fR[ba], fP[ba], t[ba], Rx[ba], fr_a[j], off_a[j])
        nq_a = 8 if fr_a[j] < 0 else fr_a[j] + 1
        na_a = 44 if fr_a[j] < 0 else 6 + 4 * (fr_a[j] + 1)
        if kind[j] == 0:
            h[j] = pa[2] - const[j]
            c0, c1, c2 = 0.0, 0.0, 1.0
        elif kind[j] == 1:
            h[j] = pa[0] * pa[0] + pa[1] * pa[1] - const[j]
            c0, c1, c2 = 2 * pa[0], 2 * pa[1], 0.0
        else:
            pb = _point_on(fR[1], fP[1], t[1], Rx[1], fr_b[j], off_b[j])
            v0, v1, v2 = pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]
            h[j] = v0 * v0 + v1 * v1 + v2 * v2 - const[j]
            c0, c1, c2 = 2 * v0, 2 * v1, 2 * v2
            nq_b = 8 if fr_b[j] < 0 else fr_b[j] + 1
            _add_point_jac(J_q, j, 8, tw_q[1], nq_b, pb, -c0, -c1, -c2)
            if parameters:
                na_b = 44 if fr_b[j] < 0 else 6 + 4 * (fr_b[j] + 1)
                _add_point_jac(J_a, j, 44, tw_a[1], na_b, pb, -c0, -c1, -c2)
        _add_point_jac(J_q, j, 8 * ba, tw_q[ba], nq_a, pa, c0, c1, c2)
        if parameters:
            _add_point_jac(J_a, j, 44 * ba, tw_a[ba], na_a, pa, c0, c1, c2)
    return h, J_q, J_a
