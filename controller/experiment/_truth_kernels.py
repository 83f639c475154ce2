r"""The truth of a whole headless run in one compiled pass (``fovcam experiment``'s Table II metrics).

What the metrics read from the true model depends on the tick's joint positions alone, so a run
without a recorder or camera vibration keeps its ``q`` (ticks, 16) and evaluates the truth once at the
end (:func:`true_views`) instead of once a tick from Python. Per tick: both true chains
(``_kernels.chain_eval``), the collision rows of ``collision_spec(platform)`` (``_kernels.collision_rows``),
and the tip in the true camera's frame with its pixel, angle and distance: the plain-loop versions of
:func:`~controller.kinematics.camera.camera_point`, :func:`~controller.kinematics.camera.project_camera`
and :func:`~controller.kinematics.camera.angle_of`, in their operations' order, so the numbers are the
per-tick path's to the bit (``tests/controller/test_truth_batch.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from controller.kinematics._kernels import chain_eval, collision_rows

__all__ = ["true_views"]


@njit(cache=True)
def _chain(q, a, jt, jc):
    """(frames_R, frames_p, t, R_x, joint twists, twists) of one chain at (q, a) (``DHChain.evaluate``)."""
    n = q.size
    p = a.size
    x, R, P, L, t = np.empty(8), np.empty((n + 1, 3, 3)), np.empty((n + 1, 3)), np.empty((6, p)), np.empty(3)
    R_x, J, J_q, tw_q = np.empty((3, 3)), np.empty((8, p)), np.empty((8, n)), np.empty((6, n))
    chain_eval(q, a, jt, jc, n, x, R, P, L, t, R_x, J, J_q, tw_q)
    return R, P, t, R_x, tw_q, L


@njit(cache=True)
def true_views(qs, a, jt1, jc1, jt2, jc2, spec, fx, fy):
    """The true tip seen by the true camera, and the collision rows, at every tick's ``q``.

    Args:
        qs (ticks, 16): joint positions; a (88,): the true parameters; jt*, jc* (8,): each chain's joint
            types and joint columns; spec: ``collision_spec(platform)``; fx, fy [px]: the true camera's focal lengths.
    Returns:
        (p_c (ticks, 3) [m] the tip in the camera frame, dist (ticks,) [m] its distance, angle (ticks,) [rad]
        from the optical axis (π at the centre), u, v (ticks,) [px] its centre-adjusted pixel, NaN when it is
        not in front of the camera, h (ticks, m) the collision rows' values).
    """
    n = qs.shape[0]
    m = spec[0].size
    p_c, dist, ang = np.empty((n, 3)), np.empty(n), np.empty(n)
    u, v, h = np.full(n, np.nan), np.full(n, np.nan), np.empty((n, m))
    for k in range(n):
        R1, P1, t1, Rx1, tq1, L1 = _chain(qs[k, :8], a[:44], jt1, jc1)
        R2, P2, t2, Rx2, tq2, L2 = _chain(qs[k, 8:], a[44:], jt2, jc2)
        h_k, _, _ = collision_rows(spec[0], spec[1], spec[2], spec[3], spec[4], spec[5], spec[6], (R1, R2),
                                   (P1, P2), (t1, t2), (Rx1, Rx2), (tq1, tq2), (L1, L2), False)
        h[k] = h_k
        d0, d1, d2 = t1[0] - t2[0], t1[1] - t2[1], t1[2] - t2[2]  # camera_point: R_camᵀ (tip − centre)
        x = Rx2[0, 0] * d0 + Rx2[1, 0] * d1 + Rx2[2, 0] * d2
        y = Rx2[0, 1] * d0 + Rx2[1, 1] * d1 + Rx2[2, 1] * d2
        z = Rx2[0, 2] * d0 + Rx2[1, 2] * d1 + Rx2[2, 2] * d2
        p_c[k, 0], p_c[k, 1], p_c[k, 2] = x, y, z
        r = math.sqrt(x * x + y * y + z * z)  # the distance, and angle_of's norm
        dist[k] = r
        ang[k] = math.pi if r == 0 else math.acos(min(1.0, max(-1.0, -z / r)))
        depth = -z  # project_camera
        if depth > 1e-9:
            u[k], v[k] = fx * x / depth, fy * y / depth
    return p_c, dist, ang, u, v, h
