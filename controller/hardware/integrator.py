"""A trivial kinematic stand-in robot: integrates the commanded joint velocities (q += q̇ dt).

Used by tests and as the ``--sim`` fallback until ``controller.system`` provides the real
simulator. Time advances by ``dt`` [s] per ``read`` after a ``command`` (simulation time), or
follows the wall clock when ``realtime=True``.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from controller.hardware.interface import JointState


class IntegratorDriver:
    def __init__(self, n: int = 16, dt: float = 0.004, q0: np.ndarray | None = None,
                 q_min: np.ndarray | None = None, q_max: np.ndarray | None = None, realtime: bool = False):
        self.n, self.dt, self.realtime = n, dt, realtime
        self.q = np.zeros(n) if q0 is None else np.array(q0, float)
        self.q_dot = np.zeros(n)
        self.q_min = np.full(n, -np.pi) if q_min is None else np.asarray(q_min, float)
        self.q_max = np.full(n, np.pi) if q_max is None else np.asarray(q_max, float)
        self.t = 0.0
        self.commands: list[np.ndarray] = []  # every command received (tests inspect it)
        self.keep_commands = False
        self._t_wall = time.perf_counter()
        self._lock = threading.Lock()

    def read(self) -> JointState:
        with self._lock:
            if self.realtime:
                now = time.perf_counter()
                step = now - self._t_wall
                self._t_wall = now
            else:
                step = self.dt
            self.q = np.clip(self.q + self.q_dot * step, self.q_min, self.q_max)
            self.t += step
            return JointState(self.t, self.q.copy(), self.q_dot.copy())

    def command(self, q_dot: np.ndarray) -> None:
        q_dot = np.asarray(q_dot, float)
        if q_dot.shape != (self.n,) or not np.all(np.isfinite(q_dot)):
            raise ValueError(f"q_dot must be a finite ({self.n},) array, got {q_dot!r}")
        with self._lock:
            self.q_dot = q_dot.copy()
            if self.keep_commands:
                self.commands.append(self.q_dot)

    def close(self) -> None:
        self.q_dot = np.zeros(self.n)
