"""The paper's experiment set-up: start poses, trajectory, and the task targets along it.

"At the start of the experiment, we manually adjusted the initial pose of R1 at the start of the
trajectory and R2 camera to point at the drill with the tip in view and in focus" (paper). We do
the same with IK on the *true* model (what the operator sees in the real image): R1's tip at the
trajectory start with the drill tilted 30° from vertical toward the stage centre, and R2's optical
centre 0.405 m from the true tip, looking down at 45° elevation, tip at the image centre.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from controller.control.neutral_view import AutoNeutralView
from controller.control.task import TaskTarget
from controller.control.trajectory import Trajectory
from controller.kinematics.axes import DRILL_AXIS, OPTICAL_AXIS
from controller.kinematics.camera import FOCUS_DISTANCE_M
from controller.kinematics.ik import solve_position_axis
from controller.kinematics.model import evaluate_model
from controller.kinematics.platform import Platform

__all__ = ["Scenario", "initial_configuration", "DRILL_AXIS_START", "VIEW_ELEVATION_DEG"]

DRILL_AXIS_START = np.array([0.0, -0.5, -np.sqrt(3) / 2])  # world: R1 (on +y) tilts its bit toward the centre
VIEW_ELEVATION_DEG = 45.0
COBOTTA_HOME = np.deg2rad([0.0, 30.0, 100.0, 0.0, 50.0, 0.0])  # DENSO HOME_POSE


def initial_configuration(platform: Platform, a_true, tip_start, q_guess=None,
                          focus_distance: float = FOCUS_DISTANCE_M) -> np.ndarray:
    """q (16,) with the true tip at ``tip_start`` (3,) [m] and the true camera looking at it in focus,
    ``focus_distance`` [m] away.

    ``q_guess``: the IK's start, (16,) [rad, m] or ``(q1, q2)`` (8,) each; default both branches at
    ``[0, 0, COBOTTA_HOME]`` (stage, rail, DENSO's HOME_POSE). A rig file gives its own
    (``branches.*.home_deg``, see ``controller.sim.setup``).
    """
    a_true = np.asarray(a_true, dtype=np.float64)
    tip_start = np.asarray(tip_start, dtype=np.float64)
    if q_guess is None:
        g1 = g2 = np.concatenate([[0.0, 0.0], COBOTTA_HOME])
    elif isinstance(q_guess, (tuple, list)) and len(q_guess) == 2:
        g1, g2 = (np.asarray(g, dtype=np.float64) for g in q_guess)
    else:
        g1, g2 = np.split(np.asarray(q_guess, dtype=np.float64), 2)
    r1, r2 = platform.r1, platform.r2
    q1 = solve_position_axis(r1.chain, a_true[:44], g1, tip_start, DRILL_AXIS, DRILL_AXIS_START,
                             r1.q_min, r1.q_max, iterations=3000, tol=1e-14)
    el = np.deg2rad(VIEW_ELEVATION_DEG)
    u = np.array([0.0, -np.cos(el), np.sin(el)])  # from the tip toward R2 (on −y)
    t_true = evaluate_model(platform, np.concatenate([q1, g2]), a_true).translation(0)
    q2 = solve_position_axis(r2.chain, a_true[44:], g2, t_true + focus_distance * u, OPTICAL_AXIS, -u,
                             r2.q_min, r2.q_max, iterations=3000, tol=1e-14)
    return np.concatenate([q1, q2])


NEUTRAL_VIEWS = ("centre", "fixed", "auto")


@dataclass
class Scenario:
    """Trajectory plus the targets the task controller gets at each time.

    ``r1_hold`` (R1's drill orientation) and ``t2_start`` (the optical centre) come from the
    *estimated* model at the start: the controller's own view.

    R2's weak neutral-view preference t_2,d (weight 1 − β):

    - ``"fixed"``: the start position of the optical centre (the paper's set-up: R2 moves only when
      the FoV and focus constraints drag it, so the tip rides the edge of the cone);
    - ``"centre"`` (default): ``t̂1 − d_focus · l̂``, the point that puts the estimated tip on the
      estimated optical axis at the focus distance, with the tip's velocity as feed-forward. R2
      then keeps the tip centred and in focus, and the FoV and focus constraints act as guards.
    - ``"auto"``: centred and in focus too, ``t̂1 + d_focus · n_d`` with the optical axis ``−n_d``,
      the viewing direction ``n_d`` chosen online to maximise the margin of R2's joint-limit, stage
      and robot-robot rows (:mod:`controller.control.neutral_view`; call :meth:`advance` once a
      tick, :meth:`target` does).

    Both controllers get the same preference, so comparisons stay fair.
    """

    trajectory: Trajectory
    r1_hold: np.ndarray
    t2_start: np.ndarray
    neutral: str = "centre"
    feed_forward: bool = True
    focus_distance: float = FOCUS_DISTANCE_M
    view: AutoNeutralView | None = field(default=None, repr=False)  # "auto": made at the first advance

    def __post_init__(self):
        if self.neutral not in NEUTRAL_VIEWS:
            raise ValueError(f"neutral must be one of {NEUTRAL_VIEWS}, got {self.neutral!r}")

    def target(self, t: float, model=None) -> TaskTarget:
        """Targets at time ``t`` [s]; ``model`` (the estimated ModelState) is needed for "centre" and "auto"."""
        if model is not None:
            self.advance(t, model)
        p, v, r = self.trajectory.sample(t)
        return self.task_target(model, p, v, r)

    def advance(self, t: float, model) -> None:
        """"auto": move the viewing direction for the tick at ``t`` [s] (once per t); otherwise nothing."""
        if self.neutral == "auto":
            self._auto_view(model).advance(t, model)

    def _auto_view(self, model) -> AutoNeutralView:
        if self.view is None:
            self.view = AutoNeutralView(model.platform, self.focus_distance)
        return self.view

    def task_target(self, model, p: np.ndarray, v: np.ndarray, r: np.ndarray | None = None) -> TaskTarget:
        """Targets for the tip at ``p`` (3,) [m] moving at ``v`` (3,) [m/s] with drill rotation ``r``
        (unit quaternion, None = hold the start rotation); ``model`` as in :meth:`target`."""
        v = v if self.feed_forward else np.zeros(3)
        r1 = self.r1_hold if r is None else r
        if self.neutral == "centre" and model is not None:
            t2 = model.translation(0) - self.focus_distance * model.optical_axis()
            return TaskTarget(p, r1, v, t2, v)
        if self.neutral == "auto" and model is not None:
            t2, t2_dot, l2, l2_dot = self._auto_view(model).target(model)
            return TaskTarget(p, r1, v, t2, v + t2_dot, l2, l2_dot, self.focus_distance)
        return TaskTarget(p, r1, v, self.t2_start, np.zeros(3))
