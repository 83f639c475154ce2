r"""The task QP of the paper (eq. control_law) over both robots' joint velocities.

.. math::
   \min_{\dot q}\; β\big(α f_{t,1} + (1-α) f_{r,1} + ‖λ\dot q_1‖²\big) + (1-β)\big(f_{t,2} + ‖λ\dot q_2‖²\big)
   \quad\text{s.t.}\quad -\dot q_{max} ≤ \dot q ≤ \dot q_{max},\; -J_h \dot q ≤ η h

with ``f_t,i = ‖J_t,i q̇_i + η_q t̃_i − ṫ_i,d‖²`` (t̃ = t̂ − t_d [m]; ṫ_d is an optional feed-forward
[m/s], zero in the paper) and ``f_r,1 = ‖N_r q̇_1 + η_q r̃_1‖²`` with the switching rotation error
``r̃ = r̂* r_d ∓ 1``. The paper writes J_r for the Jacobian of r̃; the Jacobian of ``r̂* r_d`` is
``N_r = H⁻(r_d) C4 J_r`` (as in Marinho & Adorno 2022's task error), which is what we use. R2 has a
weak preference (weight 1 − β) for a neutral view position t_2,d.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from controller.control._tick_kernels import task_tick
from controller.control.constraints import (
    FieldOfViewCone,
    FocusBand,
    JointPositionLimits,
    JointVelocityLimits,
    RobotCollision,
    StageCollision,
    VFIRows,
    stack_rows,
)
from controller.control.qp import ActiveSetQP
from controller.kinematics import dq
from controller.kinematics._task_kernels import task_objective
from controller.kinematics.model import ModelState
from controller.kinematics.platform import Platform

__all__ = ["TaskGains", "TaskTarget", "TaskController", "TaskResult", "rotation_error"]


@dataclass(frozen=True)
class TaskGains:
    """Paper constants: η_q = 3 [1/s], α = 0.99, β = 0.999; damping λ [s·(unit of task)/rad]."""

    eta_q: float = 3.0
    alpha: float = 0.99
    beta: float = 0.999
    damping: float = 0.01

    def __post_init__(self):
        if not self.eta_q > 0:
            raise ValueError(f"eta_q must be > 0 [1/s], got {self.eta_q}")
        for name in ("alpha", "beta"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if not self.damping > 0:
            raise ValueError(f"damping must be > 0, got {self.damping}")


class TaskTarget(NamedTuple):
    """Desired R1 tip position t_1,d (3,) [m], rotation r_1,d (4,), feed-forward ṫ_1,d (3,) [m/s],
    and R2's neutral optical-centre position t_2,d (3,) [m] with its feed-forward ṫ_2,d [m/s].

    Optionally (``--neutral auto``) R2's neutral optical axis l_2,d (3,, unit) with its feed-forward
    l̇_2,d [1/s] and lever ``l2_lever`` [m]: the cost then adds, with R2's weight 1 − β,
    ``‖lever · (J_l q̇_2 + η_q (l̂ − l_2,d) − l̇_2,d)‖²`` (an axis error at the lever's length).
    """

    t1: np.ndarray
    r1: np.ndarray
    t1_dot: np.ndarray
    t2: np.ndarray
    t2_dot: np.ndarray
    l2: np.ndarray | None = None
    l2_dot: np.ndarray | None = None
    l2_lever: float = 0.0


class TaskResult(NamedTuple):
    q_dot: np.ndarray  # (16,) joint velocity command, never NaN
    status: str  # "solved" | "failed"
    iterations: int
    relaxed: bool = False  # solved by the retry with violated rows held (see TaskController.step)


def rotation_error(r_hat, r_d) -> np.ndarray:
    """Switching rotation error ``r̂* r_d ∓ 1`` (4,), the sign with the smaller norm."""
    e = dq.qmul(dq.qconj(r_hat), r_d)
    # ‖e − 1‖ < ‖e + 1‖  ⇔  e_w > 0
    e[0] += -1.0 if e[0] > 0 else 1.0
    return e


class TaskController:
    """Builds and solves the task QP with a fixed number of rows (warm started)."""

    def __init__(self, platform: Platform, constraints: list, gains: TaskGains = TaskGains(),
                 velocity_scale: float = 1.0):
        self.platform = platform
        self.constraints = constraints
        self.gains = gains
        self.lb, self.ub = JointVelocityLimits(platform, velocity_scale).bounds()
        self.n_in = sum(c.n_rows for c in constraints)
        lam2 = gains.damping**2
        self._w_t1, self._w_r1, self._w2 = gains.beta * gains.alpha, gains.beta * (1 - gains.alpha), 1 - gains.beta
        self._lam2_1, self._lam2_2 = gains.beta * lam2, (1 - gains.beta) * lam2
        self.qp = ActiveSetQP(16, self.n_in)
        self._fused = _fused_families(constraints)  # the default set: the whole tick in one compiled call
        self._weights = np.array([gains.eta_q, self._w_t1, self._w_r1, self._w2, self._lam2_1, self._lam2_2])
        self._no_axis = (np.zeros((8, 8)), np.zeros(8))
        self._last_rows = self._last_h = None
        self.retries = 0  # failed solves tried again (fresh solver, violated rows held: see step)
        self.relaxed = 0  # of them, solved with the violated rows held where they are

    def objective(self, model: ModelState, target: TaskTarget) -> tuple[np.ndarray, np.ndarray]:
        """(H (16, 16), g (16,)) of the cost ½ zᵀHz + gᵀz (the paper's cost times ½·2)."""
        G = self.gains
        k1 = model.kin[0]
        t1, J_t1, _ = model.effector_point(0)
        t2, J_t2, _ = model.effector_point(1)
        H, g = task_objective(t1, J_t1[:, :8], k1.x[:4], k1.J_x[:4], t2, J_t2[:, 8:], target.t1, target.r1,
                              target.t1_dot, target.t2, target.t2_dot, G.eta_q, self._w_t1, self._w_r1, self._w2,
                              self._lam2_1, self._lam2_2)
        if target.l2 is not None:  # R2's neutral axis (auto view)
            H2, g2 = self._axis_term(model, target)
            H[8:, 8:] += H2
            g[8:] += g2
        return H, g

    def _axis_term(self, model: ModelState, target: TaskTarget) -> tuple[np.ndarray, np.ndarray]:
        """R2's neutral-axis cost, weight (1 − β) · lever²: its (8, 8) and (8,) parts of H and g."""
        l, J_l, _ = model.axis()
        J_l = J_l[:, 8:]
        w = self._w2 * target.l2_lever**2
        e = self.gains.eta_q * (l - target.l2) - target.l2_dot
        return 2.0 * w * (J_l.T @ J_l), 2.0 * w * (J_l.T @ e)

    @property
    def last_rows(self) -> list[VFIRows] | None:
        """The last step's rows per family (the fused step keeps them stacked until they are asked for)."""
        if self._last_rows is None and self._last_h is not None:
            h, C = self._last_h
            f = self._fused
            bounds = [*f.starts.tolist(), h.size]
            self._last_rows = [VFIRows(name, h[a:b], -C[a:b], None, f.eta_rows[a:b])
                               for name, a, b in zip(f.names, bounds[:-1], bounds[1:], strict=True)]
        return self._last_rows

    def last_minima(self) -> list[tuple[str, float]]:
        """The last step's smallest ``h`` per family, ``[(family, min h)]`` (the run metrics' margins)."""
        if self._last_rows is None and self._last_h is not None:
            f = self._fused
            return list(zip(f.names, np.minimum.reduceat(self._last_h[0], f.starts).tolist(), strict=True))
        return [(r.family, float(r.h.min())) for r in self.last_rows or ()]

    def _rows_fused(self, model: ModelState, target: TaskTarget):
        """(H, g, C, u, the working set's QPResult or None when it gave up) of the default families, in one
        compiled call (:func:`~controller.control._tick_kernels.task_tick`)."""
        jl, stage, robots, fov, focus = self._fused.families
        k1, k2 = model.kin
        H2, g2 = self._no_axis if target.l2 is None else self._axis_term(model, target)
        targets = np.zeros((5, 4))
        targets[0, :3], targets[1], targets[2, :3], targets[3, :3], targets[4, :3] = (
            target.t1, target.r1, target.t1_dot, target.t2, target.t2_dot)
        z, ok, changes, H, g, h, C, u = task_tick(
            model.q, (k1.frames_R, k2.frames_R), (k1.frames_p, k2.frames_p), (k1.t, k2.t), (k1.R_x, k2.R_x), k1.x,
            k1.J_x, (k1.joint_twists, k2.joint_twists), (k1.twists, k2.twists), targets, self._weights, H2, g2,
            target.l2 is not None, jl.q_min, jl.q_max, stage.spec, robots.spec, fov.cos_safe, focus.D_min,
            focus.D_max, self._fused.eta_rows, self.lb, self.ub, self.qp.tol, self.qp.max_changes)
        self._last_rows, self._last_h = None, (h, C)
        return H, g, C, u, self.qp.record(z, ok, changes)

    def step(self, model: ModelState, target: TaskTarget) -> TaskResult:
        """One tick: rows and cost at the current (q, â), solved; zero velocity on failure.

        A failed solve is tried once more from a fresh solver (the failure dropped the warm start), with
        every violated row (``h < 0``: its VFI asks the distance back at ``η|h|``, which the velocity caps
        may not allow) held where it is instead (``J q̇ ≥ 0``), a problem that ``q̇ = 0`` satisfies; only when
        that fails too is the result "failed" (``retries``, ``relaxed`` count them; ``TaskResult.relaxed``)."""
        if self._fused is not None:
            H, g, C, u, res = self._rows_fused(model, target)
            if res is None:  # the working set gave up: the general solver, as ActiveSetQP.solve does
                res = self.qp.solve_general(H, g, C=C, u=u, lb=self.lb, ub=self.ub)
        else:
            H, g = self.objective(model, target)
            rows = [c.rows(model) for c in self.constraints]
            self._last_rows, self._last_h = rows, None
            C, u = stack_rows(rows)
            res = self.qp.solve(H, g, C=C, u=u, lb=self.lb, ub=self.ub)
        relaxed = False
        if res.status != "solved":
            self.retries += 1
            violated = u < 0
            res = self.qp.solve(H, g, C=C, u=np.where(violated, 0.0, u), lb=self.lb, ub=self.ub)
            relaxed = res.status == "solved" and bool(violated.any())
            self.relaxed += relaxed
        q_dot = np.minimum(np.maximum(res.z, self.lb), self.ub) if res.status == "solved" else np.zeros(16)
        return TaskResult(q_dot, res.status, res.iterations, relaxed)


class _Fused(NamedTuple):
    """The default families as :func:`task_tick` takes them: the five families, every row's gain (50,),
    the families' names and the index of each one's first row."""

    families: tuple
    eta_rows: np.ndarray
    names: list[str]
    starts: np.ndarray


def _fused_families(constraints) -> _Fused | None:
    """:class:`_Fused` when ``constraints`` is the default set (:func:`~controller.control.constraints.
    default_constraints`'s types, in its order), else None."""
    kinds = (JointPositionLimits, StageCollision, RobotCollision, FieldOfViewCone, FocusBand)
    if len(constraints) != len(kinds) or not all(type(c) is k for c, k in zip(constraints, kinds, strict=True)):
        return None
    eta_rows = np.concatenate([np.full(c.n_rows, c.eta) for c in constraints])
    starts = np.cumsum([0] + [c.n_rows for c in constraints[:-1]])
    return _Fused(tuple(constraints), eta_rows, [c.family for c in constraints], starts)
