"""The twin's robots: the rig's true kinematics, driven by the velocity commands that arrive as CDR bytes.

Like a ros2_control forward velocity controller behind zenoh-bridge-ros2dds: each branch takes
``std_msgs/msg/Float64MultiArray`` joint velocities [rad/s, m/s] on its command key and reports
``sensor_msgs/msg/JointState`` (names in the rig's order, positions, velocities, a header stamp) on its
state key. A command holds until the next one, at most ``command_timeout_s`` (then zero, as a robot
driver's own watchdog would); one with the wrong length or a non-finite value is dropped and counted.
Velocities and positions are clipped to the true limits (:class:`~controller.sim.platform.SimPlatform`).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence

import numpy as np

from controller.hardware.cdr import CdrError, Float64MultiArrayMsg, JointStateMsg, stamp_parts
from controller.sim.platform import SimPlatform

__all__ = ["TwinRobot"]

MAX_STEP_S = 0.02  # a stalled twin thread never integrates more than this at once [s]


class TwinRobot:
    """Both branches' true robots.

    Args:
        platform, a_true, q0: the platform, the true parameters (88,) and the start joints (16,).
        joints: the joint names of each branch, in the order of q (the rig's ``[driver]``).
        command_timeout_s: a command older than this [s] counts as zero.
    """

    def __init__(self, platform, a_true, q0, joints: Sequence[Sequence[str]], command_timeout_s: float = 0.1) -> None:
        self.sim = SimPlatform(platform, a_true, q0)
        self.joints = [tuple(j) for j in joints]
        self.sizes = [len(j) for j in self.joints]
        if sum(self.sizes) != self.sim.q.size:
            raise ValueError(f"{sum(self.sizes)} joint names for {self.sim.q.size} joints")
        self.command_timeout_s = command_timeout_s
        self._cmd = [np.zeros(n) for n in self.sizes]
        self._cmd_t = [-math.inf] * len(self.sizes)
        self._q_dot = np.zeros(self.sim.q.size)
        self._last: float | None = None
        self._lock = threading.Lock()
        self.commands = 0
        self.bad_commands = 0

    def on_command(self, branch: int, payload: bytes, now: float) -> bool:
        """A command's CDR bytes for ``branch`` received at ``now`` [s]; False (and counted) if dropped."""
        try:
            v = Float64MultiArrayMsg.decode(payload).data
        except CdrError:
            v = None
        if v is None or v.shape != (self.sizes[branch],) or not np.all(np.isfinite(v)):
            self.bad_commands += 1
            return False
        with self._lock:
            self._cmd[branch], self._cmd_t[branch] = v, now
            self.commands += 1
        return True

    def step(self, now: float) -> None:
        """Integrate up to ``now`` [s] (monotonic) with the commands in force."""
        with self._lock:
            dt = 0.0 if self._last is None else min(max(now - self._last, 0.0), MAX_STEP_S)
            self._last = now
            q_dot = np.concatenate([c if now - t <= self.command_timeout_s else np.zeros_like(c)
                                    for c, t in zip(self._cmd, self._cmd_t, strict=True)])
            self.sim.step(q_dot, dt)
            self._q_dot = np.clip(q_dot, -self.sim.platform.q_dot_max, self.sim.platform.q_dot_max)

    def q(self) -> np.ndarray:
        with self._lock:
            return self.sim.q.copy()

    def joint_states(self, stamp: float) -> list[bytes]:
        """Each branch's JointState (CDR bytes), stamped ``stamp`` [s, ROS time]."""
        with self._lock:
            q, qd = self.sim.q.copy(), self._q_dot.copy()
        sec, nsec = stamp_parts(stamp)
        out, i = [], 0
        for names, n in zip(self.joints, self.sizes, strict=True):
            out.append(JointStateMsg(sec, nsec, "", list(names), q[i:i + n], qd[i:i + n]).encode())
            i += n
        return out
