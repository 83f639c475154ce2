"""Test doubles: :class:`IntegratorDriver` (q += q̇ dt) and :class:`StubCore` (linear fake kinematics).

The driver's time advances by ``dt`` [s] per ``read`` after a ``command`` (simulation time), or
follows the wall clock when ``realtime=True``.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time

import numpy as np

from controller.control.fov_metrics import THETA_SAFE_DEG
from controller.hardware.interface import JointState
from controller.runtime.core_protocol import N_JOINTS, N_PARAMS, CoreOutput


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


class StubCore:
    """IK-free stand-in so motion is observable: a linear fake "kinematics".

    Tip position ``p = c + L q[0:3]`` (L = 0.05 m per joint unit), camera aim point
    ``c + L q[8:11]``; the tip servoes to the target with gain ``k`` [1/s] plus the teleop
    feed-forward, the camera follows the tip. ``angle_to_axis_deg`` = atan(|tip − aim| / 0.405 m).
    ``fail`` injects faults: ``"nan"`` returns NaN velocities, ``"qp_failed"`` sets the status,
    ``"raise"`` raises.
    """

    n = N_JOINTS
    L = 0.05
    center = np.array([0.0, 0.0, 0.15])

    def __init__(self, gain: float = 2.0, q_dot_max: float = 1.0):
        self.q_dot_max = np.full(self.n, q_dot_max)
        self.gain = gain
        self.mode = "kinematic"
        self.a_hat = np.zeros(N_PARAMS)
        self.fail: str | None = None
        self.steps = 0
        self.measurements = 0

    def set_mode(self, mode: str) -> None:
        if mode not in ("kinematic", "adaptive"):
            raise ValueError(f"mode must be kinematic|adaptive, got {mode!r}")
        self.mode = mode

    def reset_estimate(self) -> None:
        self.a_hat[:] = 0.0

    def reanchor(self) -> None:
        pass  # the stub servoes to targets only; with none it holds

    def tip(self, q: np.ndarray) -> np.ndarray:
        return self.center + self.L * q[0:3]

    def step(self, t, q, tip_target, tip_velocity, measurement, frame_t, tip_rotation=None,
             tip_angular=None) -> CoreOutput:
        self.steps += 1
        if self.fail == "raise":
            raise RuntimeError("injected core failure")
        q = np.asarray(q, float)
        tip, aim = self.tip(q), self.center + self.L * q[8:11]
        v = np.zeros(3) if tip_target is None else self.gain * (np.asarray(tip_target) - tip)
        if tip_velocity is not None:
            v = v + tip_velocity
        q_dot = np.zeros(self.n)
        q_dot[0:3] = v / self.L
        q_dot[8:11] = (self.gain * 2 * (tip - aim) + v) / self.L
        adapted = False
        if measurement is not None and self.mode == "adaptive":
            self.measurements += 1
            self.a_hat[0] += 1e-4
            adapted = True
        angle = math.degrees(math.atan2(float(np.linalg.norm(tip - aim)), 0.405))
        metrics = {"angle_to_axis_deg": angle, "angle_to_axis_true_deg": angle, "focus_distance_m": 0.405,
                   "in_fov": angle <= THETA_SAFE_DEG, "tip_position_est": tip, "tip_position_true": tip,
                   "tip_pose_est": np.array([1.0, 0, 0, 0, 0, *(0.5 * tip)]),
                   "camera_pose": np.array([1.0, 0, 0, 0, 0, *(0.5 * aim)]), "a_hat": self.a_hat.copy(),
                   "param_error": None, "adaptation_updated": adapted, "measurement_error_deg": None,
                   "collision": False}
        if self.fail == "nan":
            q_dot[:] = np.nan
        return CoreOutput(q_dot, "qp_failed" if self.fail == "qp_failed" else "ok", metrics)


@contextlib.contextmanager
def stepping(loop, period_s: float = 0.004):
    """Step ``loop`` (a ControlLoop) every ``period_s`` [s] on a daemon thread while the block runs."""
    stop = threading.Event()

    def run():
        while not stop.is_set():
            loop.step()
            time.sleep(period_s)

    t = threading.Thread(target=run, name="stepping", daemon=True)
    t.start()
    try:
        yield loop
    finally:
        stop.set()
        t.join(5)
