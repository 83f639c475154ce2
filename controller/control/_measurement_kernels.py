r"""Compiled (numba) kernel of the adaptation's measurement terms (formulas: ``measurement_model.py``).

One call gives, for the estimated poses x̂1, x̂2 (8,) and their parameter pose Jacobians (8, 44):
the estimated line ŷ (4,), l̂_2,1 (4,), J_ŷ,â (4, 88), N_â (4, 88), J_t1,a and J_t2,a (4, 44). The
Python formulas took ~0.2 ms of small numpy calls per update; this is the same arithmetic in loops.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _hp(a):
    """H⁺(a) (4, 4): vec4(a b) = H⁺(a) vec4(b)."""
    w, x, y, z = a[0], a[1], a[2], a[3]
    return np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])


@njit(cache=True)
def _hm(a):
    """H⁻(a) (4, 4): vec4(b a) = H⁻(a) vec4(b)."""
    w, x, y, z = a[0], a[1], a[2], a[3]
    return np.array([[w, -x, -y, -z], [x, w, z, -y], [y, -z, w, x], [z, y, -x, w]])


@njit(cache=True)
def _conj(a):
    return np.array([a[0], -a[1], -a[2], -a[3]])


@njit(cache=True)
def _qmul(a, b):
    return _hp(a) @ b


@njit(cache=True)
def _c4(J):
    """C4 J: the conjugate's Jacobian (rows 1–3 negated)."""
    out = J.copy()
    out[1:] *= -1.0
    return out


@njit(cache=True)
def _translation_jacobian(x, J):
    """(4, k): ``2 H⁻(P(x)*) J_D + 2 H⁺(D(x)) C4 J_P``, as ``geometry.translation_jacobian``."""
    r, d = x[:4].copy(), x[4:].copy()
    return 2.0 * (_hm(_conj(r)) @ np.ascontiguousarray(J[4:]) + _hp(d) @ _c4(np.ascontiguousarray(J[:4])))


@njit(cache=True)
def _translation(x):
    return 2.0 * _qmul(x[4:].copy(), _conj(x[:4].copy()))


@njit(cache=True)
def estimated_line_terms(x1, x2):
    """(ŷ, l̂_2,1) (4,) each: the unit line from the optical centre to the tip, camera frame and world."""
    h = _translation(x1) - _translation(x2)
    l21 = h / math.sqrt(h @ h)
    r2 = x2[:4].copy()
    return _qmul(_qmul(_conj(r2), l21), r2), l21


@njit(cache=True)
def measurement_terms(x1, x2, Ja1, Ja2):
    """(ŷ, l̂_2,1, J_ŷ,â (4, 88), N_â (4, 88), J_t1,a (4, 44), J_t2,a (4, 44)) for one model."""
    n1, n2 = Ja1.shape[1], Ja2.shape[1]
    n = n1 + n2
    J_t1 = _translation_jacobian(x1, Ja1)
    J_t2 = _translation_jacobian(x2, Ja2)
    h = _translation(x1) - _translation(x2)
    nh = math.sqrt(h @ h)
    l21 = h / nh
    r2 = x2[:4].copy()
    r2c = _conj(r2)
    J_h = np.empty((4, n))
    J_h[:, :n1] = J_t1
    J_h[:, n1:] = -J_t2
    A = 0.5 * nh**-3 * (_hp(h) @ (_hp(h) + _hm(h))) + np.eye(4) / nh  # A2 + A3 (eq. line_jacobian)
    J_l21 = A @ J_h
    J_r2 = np.ascontiguousarray(Ja2[:4])  # R2's columns only: [0, J_r2,a]
    B13 = _hm(_qmul(l21, r2)) @ _c4(J_r2) + _hp(_qmul(r2c, l21)) @ J_r2
    J_y = (_hm(r2) @ _hp(r2c)) @ J_l21
    J_y[:, n1:] += B13
    N = np.zeros((4, n))
    N[:3, :n1] = J_t1[1:]
    N[3, n1:] = 2.0 * (l21 @ _hm(r2c)) @ J_r2
    y_hat = _qmul(_qmul(r2c, l21), r2)
    return y_hat, l21, J_y, N, J_t1, J_t2


@njit(cache=True)
def lyapunov_terms(x1, x2, Ja1, J_t1, J_t2, r1_d, t1_d, t2_d, alpha, beta):
    """``x̃ᵀ J_x,â`` (n1 + n2,) for the tip position, drill rotation and camera position blocks
    (``measurement_model.lyapunov_row``; r̃1 = r̂1* r_1,d ∓ 1, the sign with the smaller norm)."""
    n1, n2 = J_t1.shape[1], J_t2.shape[1]
    t1 = _translation(x1)
    t2 = _translation(x2)
    e = _qmul(_conj(x1[:4].copy()), r1_d)
    e[0] += -1.0 if e[0] > 0 else 1.0
    N_r1 = _hm(r1_d) @ _c4(np.ascontiguousarray(Ja1[:4]))
    row = np.zeros(n1 + n2)
    for j in range(n1):
        acc_t, acc_r = 0.0, 0.0
        for i in range(3):
            acc_t += (t1[1 + i] - t1_d[i]) * J_t1[1 + i, j]
        for i in range(4):
            acc_r += e[i] * N_r1[i, j]
        row[j] = beta * alpha * acc_t + beta * (1.0 - alpha) * acc_r
    for j in range(n2):
        acc = 0.0
        for i in range(3):
            acc += (t2[1 + i] - t2_d[i]) * J_t2[1 + i, j]
        row[n1 + j] = (1.0 - beta) * acc
    return row
