"""Motion state machine of the controller: which tip target the core gets this tick.

States: ``idle`` (nothing loaded), ``loaded``, ``running``, ``paused``, ``done`` (trajectory
finished, holding its last point), ``stopped`` (stopped or e-stopped; trajectory kept). Teleop is
a velocity overlay handled by the supervisor's deadman and allowed whenever no trajectory runs.
:meth:`Motion.check` is called on the command callback thread *before* a command is queued, so a
rejected command never changes anything; :meth:`Motion.apply` runs at the top of a tick.

Safe start: ``start`` and ``resume`` never send the tip straight to the trajectory. The first tick
after either plans an *approach* (:func:`~controller.control.approach.plan_approach`) from the current tip
to the trajectory's point at the current clock, at 75 % of the speed and acceleration caps, and
runs it before the trajectory clock moves (``approaching`` is True meanwhile, progress stays put).
Both end points lie in the (convex) workspace, so the straight approach does too; a start or resume
while the tip is outside the workspace is refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from controller.bus.fields import ValidationError
from controller.control.approach import (
    APPROACH_SPEED_FRACTION,
    MIN_APPROACH_M,
    approach_profile,
    plan_approach,
)
from controller.control.trajectory import Trajectory, TrajectoryLimits, Workspace
from controller.runtime.commands import Command


@dataclass(frozen=True)
class Approach:
    """A planned approach: ``distance_m`` [m] in ``duration_s`` [s] at ``peak_speed_m_s`` [m/s]."""

    distance_m: float
    duration_s: float
    peak_speed_m_s: float


class Target(NamedTuple):
    """One tick's tip target: ``position`` (3,) [m] and its ``velocity`` (3,) [m/s] (None = hold the
    tip), trajectory ``progress`` in [0, 1], ``finished`` (True on the tick the trajectory ends), and
    the drill ``rotation`` (unit quaternion, world frame) when the trajectory has orientations."""

    position: np.ndarray | None
    velocity: np.ndarray | None
    progress: float
    finished: bool
    rotation: np.ndarray | None = None


class Motion:
    """Args: ``workspace`` and ``limits`` (the caps every approach is planned within)."""

    def __init__(self, workspace: Workspace | None = None, limits: TrajectoryLimits | None = None) -> None:
        self.workspace, self.limits = workspace or Workspace(), limits or TrajectoryLimits()
        self.status = "idle"
        self.trajectory: Trajectory | None = None
        self.clock = 0.0  # trajectory time since start [s] (advances only while running)
        self.approach: Trajectory | None = None  # the approach being run (its own clock from 0)
        self.approach_clock = 0.0
        self.last_approach: Approach | None = None  # set when one is planned; the loop reports it
        self._approach_due = False  # start/resume accepted: plan an approach at the next tick

    @property
    def approaching(self) -> bool:
        return self.approach is not None

    def check(self, cmd: Command, estop: bool, tip: np.ndarray | None = None) -> None:
        """Raise :class:`ValidationError` if ``cmd`` is not allowed in the current state.

        ``tip`` (3,) [m] the current (estimated) tip, if known: start and resume need it inside
        the workspace, since the approach runs from there.
        """
        s, name = self.status, cmd.name
        if name in ("start", "resume") and tip is not None:
            self.workspace.check(np.asarray(tip, dtype=float)[None], "tip")
        if estop and name in ("start", "resume", "teleop"):
            raise ValidationError("estop", f"e-stop is latched: {name} refused until estop_reset")
        if name == "load_trajectory" and s in ("running", "paused"):
            raise ValidationError("motion", f"a trajectory is {s}: stop it before loading another")
        if name == "start":
            if self.trajectory is None:
                raise ValidationError("motion", "no trajectory loaded")
            if s in ("running", "paused"):
                raise ValidationError("motion", f"trajectory already {s}: stop it first")
        if name == "pause" and s != "running":
            raise ValidationError("motion", f"pause needs a running trajectory (state is {s})")
        if name == "resume" and s != "paused":
            raise ValidationError("motion", f"resume needs a paused trajectory (state is {s})")
        if name == "teleop" and s == "running":
            raise ValidationError("motion", "teleop refused while a trajectory runs: pause or stop first")
        if name == "estop_reset" and not estop:
            raise ValidationError("estop", "e-stop is not latched")

    def apply(self, cmd: Command) -> str | None:
        """Apply an accepted command; returns the new status if it changed."""
        before, name = self.status, cmd.name
        if name == "load_trajectory":
            self.trajectory, self.clock, self.status = cmd.trajectory, 0.0, "loaded"
        elif name == "start" and self.trajectory is not None and self.status not in ("running", "paused"):
            self.clock, self.status, self._approach_due = 0.0, "running", True
        elif name == "pause" and self.status == "running":
            self.status = "paused"
        elif name == "resume" and self.status == "paused":
            self.status, self._approach_due = "running", True
        elif name in ("stop", "estop") and self.status in ("running", "paused", "done"):
            self.status, self.clock = "stopped", 0.0
        if self.status != "running":
            self.approach, self._approach_due = None, False
        return self.status if self.status != before else None

    def _approach_to(self, tip: np.ndarray, clock: float) -> tuple[np.ndarray, Approach]:
        """The goal (the trajectory's point at ``clock`` [s]) and the approach from ``tip`` to it."""
        goal = self.trajectory.position_at(self.trajectory.t0 + clock)
        dist = float(np.linalg.norm(goal - tip))
        if dist < MIN_APPROACH_M:
            return goal, Approach(dist, 0.0, 0.0)
        L, f = self.limits, APPROACH_SPEED_FRACTION
        return goal, Approach(dist, *approach_profile(dist, f * L.max_speed, f * L.max_accel))

    def approach_estimate(self, tip: np.ndarray | None) -> dict:
        """What an approach from ``tip`` (3,) [m] would be now: ``approach_m`` [m], ``approach_s`` [s]."""
        if tip is None or self.trajectory is None:
            return {}
        _, a = self._approach_to(tip, self.clock if self.status == "paused" else 0.0)
        return {"approach_m": a.distance_m, "approach_s": a.duration_s}

    def _plan(self, tip: np.ndarray | None) -> None:
        self._approach_due = False
        if tip is None:  # no tip known yet (first tick): the core's error limit still caps the speed
            return
        goal, a = self._approach_to(tip, self.clock)
        if a.duration_s == 0.0:
            return
        L = self.limits
        self.approach, self.approach_clock = plan_approach(tip, goal, L.max_speed, L.max_accel), 0.0
        self.last_approach = a

    def target(self, dt: float, tip: np.ndarray | None = None) -> Target:
        """This tick's :class:`Target`; advances the clock by ``dt`` [s].

        ``tip`` (3,) [m] the current estimated tip, used to plan the approach after start/resume.
        """
        traj = self.trajectory
        if traj is None:
            return Target(None, None, 0.0, False)
        if self.status == "running" and self._approach_due:
            self._plan(tip)
        progress = min(1.0, self.clock / traj.duration) if traj.duration > 0 else 0.0
        if self.status == "running" and self.approach is not None:
            p, v, _ = self.approach.sample(self.approach_clock)
            if self.approach_clock >= self.approach.duration:
                self.approach = None  # reached: the trajectory clock starts with the next tick
            self.approach_clock += dt
            # the drill turns toward the trajectory's rotation meanwhile (the core caps its rate)
            return Target(p, v, progress, False, traj.orientation_at(traj.t0 + self.clock))
        if self.status == "running":
            p, v, r = traj.sample(traj.t0 + self.clock)
            finished = self.clock >= traj.duration
            if finished:
                self.status = "done"
            self.clock += dt
            return Target(p, v, (min(1.0, self.clock / traj.duration) if traj.duration > 0 else 1.0), finished, r)
        if self.status == "done":
            return Target(traj.position[-1].copy(), np.zeros(3), 1.0, False, traj.orientation_at(traj.t[-1]))
        return Target(None, None, progress, False)
