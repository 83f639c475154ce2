"""A fake ROS 2 robot behind zenoh-bridge-ros2dds, for the hardware-mode tests: a thread that publishes
CDR ``sensor_msgs/JointState`` on each branch's state key at ``rate_hz`` (250 Hz) and integrates the
``std_msgs/Float64MultiArray`` velocities [rad/s, m/s] it receives on the command keys (q += q̇ dt)."""

from __future__ import annotations

import threading
import time

import numpy as np

from controller.hardware.cdr import Float64MultiArrayMsg, JointStateMsg


class FakeRobot:
    """``branches``: (name, joints, state_key, command_key) per branch, in q order; ``q0`` (n,).

    ``commands``: every command received, ``(time.monotonic(), branch index, data)``;
    ``last_state_t``: when the last JointState was put [s, monotonic]. :meth:`pause` stops
    publishing (the robot falls silent), :meth:`resume` starts again, :meth:`close` ends it.
    """

    def __init__(self, session, branches, q0, rate_hz: float = 250.0, names=None):
        self.session, self.branches, self.dt = session, list(branches), 1.0 / rate_hz
        self.q = np.array(q0, dtype=float)
        self.q_dot = np.zeros_like(self.q)
        self.names = names  # override of the published names per branch (start-up check tests)
        self.commands: list[tuple[float, int, np.ndarray]] = []
        self.last_state_t: float | None = None
        self.publishing = threading.Event()
        self.publishing.set()
        self._stop, self._lock = threading.Event(), threading.Lock()
        self._pubs = [session.declare_publisher(b[2]) for b in self.branches]
        self._subs = [session.declare_subscriber(b[3], self._on_command(i)) for i, b in enumerate(self.branches)]
        self._thread = threading.Thread(target=self._run, name="fake-robot", daemon=True)
        self._thread.start()

    def _slice(self, i: int) -> slice:
        start = sum(len(b[1]) for b in self.branches[:i])
        return slice(start, start + len(self.branches[i][1]))

    def _on_command(self, i: int):
        def cb(sample) -> None:
            data = Float64MultiArrayMsg.decode(sample.payload.to_bytes()).data
            with self._lock:
                self.commands.append((time.monotonic(), i, data))
                self.q_dot[self._slice(i)] = data
        return cb

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            next_t += self.dt
            with self._lock:
                self.q += self.q_dot * self.dt
                q = self.q.copy()
            if self.publishing.is_set():
                now = time.time()
                for i, (b, pub) in enumerate(zip(self.branches, self._pubs, strict=True)):
                    names = list(b[1]) if self.names is None else list(self.names[i])
                    pos = q[self._slice(i)]
                    pub.put(JointStateMsg(int(now), int(now % 1 * 1e9), "", names, pos, np.zeros(len(pos)),
                                          np.zeros(0)).encode())
                self.last_state_t = time.monotonic()
            time.sleep(max(0.0, next_t - time.monotonic()))

    def pause(self) -> float:
        """Stop publishing; returns the time of the last JointState put [s, monotonic]."""
        self.publishing.clear()
        time.sleep(2 * self.dt)  # let a put in progress finish
        return self.last_state_t

    def resume(self) -> None:
        self.publishing.set()

    def commands_since(self, t: float) -> list[tuple[float, int, np.ndarray]]:
        with self._lock:
            return [c for c in self.commands if c[0] >= t]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        for h in [*self._subs, *self._pubs]:
            h.undeclare()
