"""One adaptation update between its stages: :class:`PreparedUpdate` (made by ``AdaptiveController.prepare``
from the frame), :class:`UpdateRows` (its rows at the current q, ``update_rows``), then ``solve_update``;
and the exact enforcement of the QP's equality and Lyapunov row on its solution (:func:`enforce_exactly`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.control._qp_kernels import null_space_part
from controller.control.qp import low_rank_hessian

__all__ = ["PreparedUpdate", "UpdateRows", "enforce_exactly"]


def enforce_exactly(a_dot, N_a, lyap):
    """Remove the solver's O(eps) residuals: N_a ȧ = 0 and x̃ᵀ J ȧ ≤ 0 then hold to round-off.

    ȧ is projected onto null(N_a); if the Lyapunov row is still positive, its component along the
    (null-space projected) row is removed, which keeps N_a ȧ = 0 and makes the row exactly 0.
    """
    # projection onto null(N_a): x − N_aᵀ (N_a N_aᵀ)⁻¹ N_a x (N_a has full row rank; pinv if not)
    X = np.stack([a_dot, lyap], axis=1)
    try:
        Y = null_space_part(np.ascontiguousarray(N_a), X)
    except np.linalg.LinAlgError:
        Y = np.linalg.pinv(N_a) @ (N_a @ X)
    a_dot, v = a_dot - Y[:, 0], lyap - Y[:, 1]
    s = float(lyap @ a_dot)
    vv = float(v @ v)
    if s > 0 and vv > 0:
        a_dot = a_dot - (s / vv) * v
    return a_dot


@dataclass(frozen=True)
class PreparedUpdate:
    """An adaptation update between :meth:`AdaptiveController.prepare` and the stages that finish it
    (``complete``, or ``update_rows`` then ``solve_update``): the frame's
    joint positions ``q``, the â it was built on, ``N_a`` (4, n), the QP's Hessian as
    ``H = diag(d) + WᵀW`` (``d`` (n,) the damping, ``W = √2 J_ŷ,â`` (rows, n)) and ``g`` (n,), the model at
    the frame, the tip's measurement error [rad] and the number of measurement rows; n = 88, or 91 with
    the intrinsics. ``z_eq``: the QP's solution with its equalities only, over the solved columns
    (:func:`~controller.control.qp.equality_qp_low_rank`; None when singular, and proxsuite solves)."""

    q: np.ndarray
    a_hat: np.ndarray
    N_a: np.ndarray
    d: np.ndarray
    W: np.ndarray
    g: np.ndarray
    model_f: object
    error_rad: float
    rows: int  # measurement rows: 4 (tip), 8 (tip and shaft keypoint)
    z_eq: np.ndarray | None

    @property
    def H(self) -> np.ndarray:
        """The QP's Hessian (n, n), formed (the solver's closed form does not need it)."""
        return low_rank_hessian(self.d, self.W)


@dataclass(frozen=True)
class UpdateRows:
    """The inequality rows of an update's QP at the q where they were evaluated: ``C`` (1 + m, n) with the
    Lyapunov row ``lyap`` (n,) first and the parameter-space VFIs' ``−J_h,a`` below it, ``C ȧ ≤ u``
    (``u`` (1 + m,): 0, then ``f η max(h, 0)``); n = 88, or 91 with the intrinsics (zero columns)."""

    C: np.ndarray
    lyap: np.ndarray
    u: np.ndarray
