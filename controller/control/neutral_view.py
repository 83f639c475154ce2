r"""Autonomous neutral view of R2 (``--neutral auto``): the viewing direction that maximises R2's margins.

R2's weak task (weight 1 − β) puts its optical centre at ``t_2,d = t̂1 + d·n_d`` and its optical axis
at ``l_d = −n_d``: the estimated tip on the optical axis at the focus distance ``d`` (so the FoV and
focus rows are at their largest margin for every ``n_d``), seen from the unit direction ``n_d``
(tip → camera). ``n_d`` is chosen online by a rate-limited gradient flow on a smooth margin of
R2's other VFI rows (joint limits, stage, robot-robot):

.. math::
   m(n) = \mathrm{softmin}_κ\big(x(n)\big) = -\tfrac1κ \log \textstyle\sum_k e^{-κ x_k(n)},
   \qquad x(n) = \big(h_0 + G\,(n - n_0)\big) / s

with ``h_0`` (m,) the rows now, ``s`` (m,) their scales (each row's own units, so that ``x`` is
dimensionless and ≈ 1 "far"), ``n_0 = −l̂`` the present viewing direction and ``G = J_{h,q_2} A``
the first-order change of the rows when R2 moves to view from ``n``: ``δq_2 = A δn`` is the damped
least-squares motion (the task QP's own, damping λ) that moves the optical centre by ``d δn`` and
the axis by ``−δn``.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from controller.control.constraints import RobotCollision, StageCollision, merge_collision_specs

__all__ = ["soft_min", "view_jacobian", "view_margin", "tangent_step", "AutoNeutralView"]


def soft_min(x: np.ndarray, kappa: float) -> tuple[float, np.ndarray]:
    """``(m, w)``: the soft-min ``−log Σ exp(−κ x)/κ`` of ``x`` (k,) and its gradient ``w = ∂m/∂x``
    (k,), the softmax weights (≥ 0, sum 1). ``m ≤ min(x)`` and ``m ≥ min(x) − log(k)/κ``."""
    x = np.asarray(x, dtype=np.float64)
    x_min = float(x.min())
    e = np.exp(-kappa * (x - x_min))
    s = float(e.sum())
    return x_min - np.log(s) / kappa, e / s


def view_jacobian(J_t2: np.ndarray, J_l: np.ndarray, d: float, damping: float) -> np.ndarray:
    """``A`` (8, 3): R2's joint motion ``δq_2 = A δn`` [rad or m per rad] that moves its optical centre by
    ``d δn`` [m] and its axis by ``−δn``, by damped least squares on ``[J_t2; d J_l]`` (6, 8).

    Args:
        J_t2 (3, 8): Jacobian of R2's optical centre [m/rad]; J_l (3, 8): of its optical axis [1/rad].
        d: the focus distance [m]; damping: λ of the task QP [m/rad].
    """
    J = np.vstack([J_t2, d * J_l])
    target = np.vstack([d * np.eye(3), -d * np.eye(3)])
    return J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), target)


def view_margin(n, n0, h0, G, scale, kappa) -> tuple[float, np.ndarray]:
    """``(m, ∂m/∂n (3,))``: the soft-min margin of the rows predicted at viewing direction ``n`` (3,).

    Args:
        n, n0: the viewing direction asked and the present one (3,) (unit; ``n`` is used as given).
        h0 (k,): the rows' values at ``n0``; G (k, 3): ``∂h/∂n``; scale (k,): > 0, units of h.
        kappa: soft-min sharpness (> 0, dimensionless).
    """
    x = (h0 + G @ (np.asarray(n) - n0)) / scale
    m, w = soft_min(x, kappa)
    return m, G.T @ (w / scale)


def _rotate_toward(a: np.ndarray, b: np.ndarray, max_angle: float) -> np.ndarray:
    """Unit ``a`` turned toward unit ``b`` on their great circle by at most ``max_angle`` [rad]."""
    c = float(np.clip(a @ b, -1.0, 1.0))
    angle = np.arccos(c)
    if angle <= max_angle:
        return b
    perp = b - c * a
    perp /= np.linalg.norm(perp)
    return np.cos(max_angle) * a + np.sin(max_angle) * perp


def tangent_step(n: np.ndarray, grad: np.ndarray, gain: float, dt: float, max_rate: float) -> np.ndarray:
    """``n`` (unit, 3) after ``dt`` [s] of gradient flow ``ṅ = gain · (I − nnᵀ) grad`` [rad/s], its speed
    capped at ``max_rate`` [rad/s]; the result is unit."""
    g_t = grad - (grad @ n) * n
    rate = gain * float(np.linalg.norm(g_t))
    if rate * dt <= 1e-15:
        return n.copy()
    angle = min(rate, max_rate) * dt
    axis = g_t / np.linalg.norm(g_t)
    return np.cos(angle) * n + np.sin(angle) * axis


class AutoNeutralView:
    """The state of ``--neutral auto``: the viewing direction ``n_d`` and its rate ``ṅ_d``.

    Call :meth:`advance` once per tick with the estimated model (a second call at the same time is a
    no-op; an earlier time, or one more than ``max_gap`` [s] later, restarts at the present view);
    :meth:`target` reads ``(t_2,d, ṫ_2,d offset, l_d, l̇_d)`` without changing anything.

    Args:
        platform: the platform (its R2 joint limits and collision points).
        focus_distance: d [m]. damping: λ of the task QP [m/rad].
        kappa: soft-min sharpness. gain: gradient-flow gain [rad²/s]. max_rate: cap on |ṅ_d| [rad/s].
        max_lead: most angle [rad] n_d may lead the present view (the linear model's trust region).
        steps: gradient sub-steps per update. every: ticks per update (the rows' cost).
        plane_scale: scale of the stage plane rows [m].
        max_gap: a tick gap [s] longer than this restarts at the present view (a paused loop).
    """

    def __init__(self, platform, focus_distance: float, damping: float = 0.01, kappa: float = 10.0,
                 gain: float = 0.3, max_rate: float = np.deg2rad(3.0), max_lead: float = np.deg2rad(3.0),
                 steps: int = 2, every: int = 5, plane_scale: float = 0.1, max_gap: float = 0.1):
        for name, v in (("focus_distance", focus_distance), ("damping", damping), ("kappa", kappa),
                        ("gain", gain), ("max_rate", max_rate), ("max_lead", max_lead), ("plane_scale", plane_scale),
                        ("max_gap", max_gap)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v}")
        if steps < 1 or every < 1:
            raise ValueError(f"steps and every must be ≥ 1, got steps={steps}, every={every}")
        self.d, self.damping, self.kappa, self.gain = float(focus_distance), float(damping), float(kappa), float(gain)
        self.max_rate, self.max_lead, self.steps = float(max_rate), float(max_lead), int(steps)
        self.max_gap, self.every = float(max_gap), int(every)
        stage = StageCollision(platform)
        keep = stage.spec[1] == 1  # R2's stage rows; every robot-robot row moves with R2
        r2_stage = SimpleNamespace(spec=tuple(p[keep] for p in stage.spec))
        self.spec = merge_collision_specs([r2_stage, RobotCollision()])
        # the same rows within collision_spec(platform) (all stage rows, then the robot-robot rows)
        self._in_platform_spec = np.concatenate([np.flatnonzero(keep), keep.size + np.arange(RobotCollision().n_rows)])
        self.families = ("joint_limits",) * 16 + ("stage",) * int(keep.sum()) + ("robots",) * RobotCollision().n_rows
        kinds, consts = self.spec[0], self.spec[6]
        # plane rows [m] over plane_scale; squared-distance rows [m²] over their own d_safe²
        coll_scale = np.where(kinds == 0, plane_scale, consts)
        self.q_min, self.q_max = platform.q_min[8:], platform.q_max[8:]
        span = self.q_max - self.q_min
        self.scale = np.concatenate([span, span, coll_scale])
        fam = np.asarray(self.families)
        self._family_rows = {f: np.flatnonzero(fam == f) for f in dict.fromkeys(self.families)}
        self.J_joint = np.vstack([np.eye(8), -np.eye(8)])
        self.n_d: np.ndarray | None = None
        self.n_dot = np.zeros(3)
        self.omega = np.zeros(3)  # angular velocity of n_d [rad/s] until the next update
        self._ticks = 0
        self.last_t: float | None = None
        self.last_margin = np.nan  # soft-min margin predicted at n_d (dimensionless), for metrics

    def rows(self, model) -> tuple[np.ndarray, np.ndarray]:
        """R2's rows ``h`` (k,) and their Jacobian in R2's joints (k, 8): joint limits (16), stage, robots."""
        q2 = model.q[8:]
        h_c, J_c, _ = model.collision_rows(self.spec)
        h = np.concatenate([q2 - self.q_min, self.q_max - q2, h_c])
        return h, np.vstack([self.J_joint, J_c[:, 8:]])

    def normalised_margins(self, model, h_platform=None) -> dict[str, float]:
        """The smallest ``h / scale`` of R2's rows per family (dimensionless; joint limits: distance over
        the joint's range, 0.5 at mid-range; squared distances: ``D / D_safe − 1``; stage plane: m / plane_scale).

        ``h_platform``: the model's ``collision_rows(collision_spec(platform))[0]`` when the caller has them
        (R2's rows are taken from there instead of evaluated again)."""
        h_c = model.collision_rows(self.spec)[0] if h_platform is None else h_platform[self._in_platform_spec]
        return self._margins(model.q[8:], h_c)

    def normalised_margins_over(self, qs: np.ndarray, h_platform: np.ndarray) -> dict[str, float]:
        """:meth:`normalised_margins`, the smallest over a run's ticks: ``qs`` (ticks, 16) and their
        ``h_platform`` (ticks, m) (``experiment._truth_kernels.true_views``)."""
        return self._margins(qs[:, 8:], h_platform[:, self._in_platform_spec])

    def _margins(self, q2: np.ndarray, h_c: np.ndarray) -> dict[str, float]:
        """The smallest ``h / scale`` per family of R2's rows at ``q2`` (…, 8) with collision rows ``h_c`` (…, k)."""
        x = np.concatenate([q2 - self.q_min, self.q_max - q2, h_c], axis=-1) / self.scale
        return {f: float(x[..., rows].min()) for f, rows in self._family_rows.items()}

    def advance(self, t: float, model) -> None:
        """One tick at time ``t`` [s] on the estimated ``model``: ``n_d`` turns at the angular velocity ``ω``
        set by the last update (kept within ``max_lead`` of the present view); every ``every`` ticks
        the update plans ``ω`` for the next ``every`` ticks by ``steps`` steps of the gradient flow."""
        n0 = -model.optical_axis()
        if self.n_d is None or self.last_t is None or t < self.last_t or t - self.last_t > self.max_gap:
            self.n_d, self.n_dot, self.last_t = n0.copy(), np.zeros(3), t
            self.omega, self._ticks = np.zeros(3), 0
            return
        dt = t - self.last_t
        if dt <= 0:
            return
        self.last_t = t
        w = self.omega
        angle = float(np.sqrt(w @ w)) * dt
        n = self.n_d
        if angle > 0:
            n = np.cos(angle) * n + np.sin(angle) * np.cross(w / (angle / dt), n)
        n = _rotate_toward(n0, n, self.max_lead)  # within the trust region around the present view
        self.n_dot = (n - self.n_d) / dt
        self.n_d = n
        self._ticks += 1
        if self._ticks >= self.every:
            self._ticks = 0
            self._plan(model, n0, self.every * dt)

    def _plan(self, model, n0: np.ndarray, horizon: float) -> None:
        """ω [rad/s] (⊥ n_d) that takes ``n_d`` where ``steps`` gradient-flow steps over ``horizon`` [s] go."""
        h0, J_h = self.rows(model)
        J_t2 = model.effector_point(1)[1][:, 8:]
        J_l = model.axis()[1][:, 8:]
        G = J_h @ view_jacobian(J_t2, J_l, self.d, self.damping)
        n = self.n_d
        for _ in range(self.steps):
            _, grad = view_margin(n, n0, h0, G, self.scale, self.kappa)
            n = tangent_step(n, grad, self.gain, horizon / self.steps, self.max_rate)
        n = _rotate_toward(n0, n, self.max_lead)
        axis = np.cross(self.n_d, n)
        s = float(np.sqrt(axis @ axis))
        self.omega = np.zeros(3) if s < 1e-15 else axis / s * (np.arctan2(s, float(self.n_d @ n)) / horizon)
        self.last_margin = view_margin(n, n0, h0, G, self.scale, self.kappa)[0]

    def target(self, model) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(t_2,d (3,) [m], d·ṅ_d (3,) [m/s], l_d (3,), l̇_d (3,) [1/s])``; before the first
        :meth:`advance` the present view (the "centre" target)."""
        n = -model.optical_axis() if self.n_d is None else self.n_d
        return model.translation(0) + self.d * n, self.d * self.n_dot, -n, -self.n_dot
