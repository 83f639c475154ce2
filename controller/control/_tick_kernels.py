r"""The task QP of one tick in one compiled call (:meth:`controller.control.task.TaskController.step`).

For the paper's constraint set (:func:`~controller.control.constraints.default_constraints`: joint
positions, stage, robots, FoV cone, focus band, in that order) the tick's cost, its 50 VFI rows and the
working-set solve are the same compiled kernels the families and :class:`~controller.control.qp.ActiveSetQP`
call one by one (``_task_kernels``, ``_kernels.collision_rows``, ``_qp_kernels.active_set_qp``), called here
in the same order on the same arrays, so the numbers are the same to the bit; what goes is the Python
between them (a tick's compiled arithmetic is ~14 µs of the ~300 µs it took: ``bench.tick_floor``). The
formulas stay where they are documented: the families' modules and :mod:`controller.control.task`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from controller.control._qp_kernels import active_set_qp
from controller.kinematics._kernels import collision_rows
from controller.kinematics._task_kernels import (
    cone_cosine,
    focus_rows,
    task_objective,
    twist_direction_jacobian,
    twist_point_jacobian,
)

__all__ = ["task_tick"]


@njit(cache=True)
def task_tick(q, fR, fP, t, Rx, x1, J_x1, tw_q, tw_a, targets, weights, H2, g2, use_axis, q_min, q_max,
              stage, robots, cos_safe, D_min, D_max, eta_rows, lb, ub, tol, max_changes):
    """Cost, rows and working-set solve of the task QP with the default families.

    Args:
        q (16,): joint positions; fR, fP, t, Rx, tw_q, tw_a: per-branch tuples of the chains' frame
            rotations, origins, effector translation and rotation, joint and parameter twists;
            x1 (8,), J_x1 (8, 8): R1's effector pose and pose Jacobian.
        targets (5, 4): rows t1_d, r1_d, ṫ1_d, t2_d, ṫ2_d (the 3-vectors in the first three columns).
        weights (6,): η_q, βα, β(1 − α), 1 − β, βλ², (1 − β)λ² (:class:`~controller.control.task.TaskController`).
        H2 (8, 8), g2 (8,): R2's neutral-axis cost term, added when ``use_axis``.
        q_min, q_max (16,): the joint-position family's limits; stage, robots: the collision families'
            kernel specs; cos_safe: the cone's cosine; D_min, D_max [m²]: the focus band's squared
            distances; eta_rows (50,): every row's gain; lb, ub (16,): the velocity box; tol, max_changes:
            the working set's.
    Returns:
        (z (16,), ok, changes, H (16, 16), g (16,), h (50,), C (50, 16), u (50,)): the rows ``C z ≤ u``
        with ``C = −J_q``, ``u = η h`` (``stack_rows``).
    """
    J_t1 = twist_point_jacobian(tw_q[0], t[0], 0, 16)
    J_t2 = twist_point_jacobian(tw_q[1], t[1], 8, 16)
    w = weights
    H, g = task_objective(t[0], J_t1[:, :8], x1[:4], J_x1[:4], t[1], J_t2[:, 8:], targets[0, :3], targets[1],
                          targets[2, :3], targets[3, :3], targets[4, :3], w[0], w[1], w[2], w[3], w[4], w[5])
    if use_axis:
        for i in range(8):
            for j in range(8):
                H[8 + i, 8 + j] += H2[i, j]
            g[8 + i] += g2[i]
    m_s, m_r = stage[0].size, robots[0].size
    m = 32 + m_s + m_r + 3
    h = np.empty(m)
    J = np.zeros((m, 16))
    for i in range(16):  # JointPositionLimits: q − q_min ≥ 0, q_max − q ≥ 0
        h[i] = q[i] - q_min[i]
        h[16 + i] = q_max[i] - q[i]
        J[i, i] = 1.0
        J[16 + i, i] = -1.0
    r = 32
    for spec, n_rows in ((stage, m_s), (robots, m_r)):
        h_c, J_c, _ = collision_rows(spec[0], spec[1], spec[2], spec[3], spec[4], spec[5], spec[6], fR, fP, t, Rx,
                                     tw_q, tw_a, False)
        h[r:r + n_rows] = h_c
        J[r:r + n_rows] = J_c
        r += n_rows
    v = t[0] - t[1]  # tip − optical centre and R2's optical axis (ModelState.tip_in_camera)
    J_v = J_t1 - J_t2
    l = -Rx[1][:, 2]
    J_l = twist_direction_jacobian(tw_q[1], l, 8, 16)
    c, J_cone = cone_cosine(v, J_v, l, J_l)
    h[r] = c - cos_safe
    J[r] = J_cone
    h_f, J_f = focus_rows(v, J_v, D_min, D_max)
    h[r + 1:r + 3] = h_f
    J[r + 1:r + 3] = J_f
    C = -J
    u = eta_rows * h
    z, ok, changes = active_set_qp(H, g, C, u, lb, ub, tol, max_changes)
    return z, ok, changes, H, g, h, C, u
