"""Motion state machine of the controller: which tip target the core gets this tick.

States: ``idle`` (nothing loaded), ``loaded``, ``running``, ``paused``, ``done`` (trajectory
finished, holding its last point), ``stopped`` (stopped or e-stopped; trajectory kept). Teleop is
a velocity overlay handled by the supervisor's deadman and allowed whenever no trajectory runs.
:meth:`Motion.check` is called on the command callback thread *before* a command is queued, so a
rejected command never changes anything; :meth:`Motion.apply` runs at the top of a tick.
"""

from __future__ import annotations

import numpy as np

from controller.bus.messages import ValidationError
from controller.commands import Command, Trajectory


class Motion:
    def __init__(self) -> None:
        self.status = "idle"
        self.trajectory: Trajectory | None = None
        self.clock = 0.0  # trajectory time since start [s] (advances only while running)
        self._hold: np.ndarray | None = None

    def check(self, cmd: Command, estop: bool) -> None:
        """Raise :class:`ValidationError` if ``cmd`` is not allowed in the current state."""
        s, name = self.status, cmd.name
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
            self.clock, self.status = 0.0, "running"
        elif name == "pause" and self.status == "running":
            self.status = "paused"
        elif name == "resume" and self.status == "paused":
            self.status = "running"
        elif name in ("stop", "estop") and self.status in ("running", "paused", "done"):
            self.status, self.clock = "stopped", 0.0
        return self.status if self.status != before else None

    def target(self, dt: float) -> tuple[np.ndarray | None, float, bool]:
        """``(tip_target, progress, finished_now)`` for this tick; advances the clock by ``dt`` [s]."""
        traj = self.trajectory
        if traj is None:
            return None, 0.0, False
        if self.status == "running":
            p = traj.position_at(traj.t0 + self.clock)
            finished = self.clock >= traj.duration
            if finished:
                self.status = "done"
            self.clock += dt
            return p, (min(1.0, self.clock / traj.duration) if traj.duration > 0 else 1.0), finished
        if self.status == "done":
            return traj.position[-1].copy(), 1.0, False
        progress = min(1.0, self.clock / traj.duration) if traj.duration > 0 else 0.0
        return None, progress, False
