"""Damped least-squares inverse kinematics for set-up poses (not used inside the control loop).

Used to place the robots at the start of an experiment, as the paper's operators did by hand:
R1's tip at the trajectory start, R2's camera looking at it from the focus distance.
"""

from __future__ import annotations

import numpy as np

from controller.kinematics import dq
from controller.kinematics.chain import DHChain, direction_jacobian, point_jacobian

__all__ = ["IKError", "solve_position_axis"]


class IKError(RuntimeError):
    """The IK did not reach the requested tolerance."""


def solve_position_axis(
    chain: DHChain,
    a,
    q0,
    t_d,
    axis_local,
    axis_d,
    q_min,
    q_max,
    *,
    axis_weight: float = 0.2,
    damping: float = 1e-3,
    iterations: int = 400,
    tol: float = 1e-7,
) -> np.ndarray:
    """Joint positions putting the effector origin at ``t_d`` [m] with ``axis_local`` along ``axis_d``.

    Args:
        axis_local: effector-frame axis (3,) to align, e.g. (0, 0, -1) for the optical axis.
        axis_d: desired world direction (3,), normalised here.
        axis_weight: weight [m] of the direction error against the position error.
    Raises:
        IKError: when the residual stays above ``tol`` (squared, m²) after ``iterations``.
    """
    q = np.clip(np.asarray(q0, dtype=np.float64).copy(), q_min, q_max)
    t_d = np.asarray(t_d, dtype=np.float64)
    axis_local = np.asarray(axis_local, dtype=np.float64)
    axis_d = np.asarray(axis_d, dtype=np.float64) / np.linalg.norm(axis_d)
    err2 = np.inf
    for _ in range(iterations):
        k = chain.evaluate(q, a, parameters=False)
        t = dq.translation(k.x)[1:]
        axis = dq.rotation_matrix(k.x[:4]) @ axis_local
        e = np.concatenate([t_d - t, axis_weight * (axis_d - axis)])
        err2 = float(e @ e)
        if err2 < tol:
            return q
        tw = k.joint_twists
        J = np.vstack([point_jacobian(tw, t), axis_weight * direction_jacobian(tw, axis)])
        step = np.linalg.solve(J.T @ J + damping * np.eye(q.size), J.T @ e)
        q = np.clip(q + step, q_min, q_max)
    raise IKError(f"IK residual {err2:.3g} m² above tol {tol:.3g} after {iterations} iterations")
