"""The control core the loop drives: the :class:`ControlCore` protocol, a :class:`StubCore`, factories.

The real core (task QP + adaptation QP, ``controller.system``) is written separately; the loop and
everything on the bus only rely on this protocol. ``make_sim_core``/``make_sim_driver`` import
``controller.system`` lazily and fall back, with a warning, to :class:`StubCore` and
:class:`~controller.hardware.integrator.IntegratorDriver` while it does not exist.
"""

from __future__ import annotations

import importlib
import logging
import math
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from controller.hardware.integrator import IntegratorDriver
from controller.hardware.interface import RobotDriver, TipResultLike
from controller.metrics import THETA_SAFE_DEG

log = logging.getLogger(__name__)

N_JOINTS = 16
N_PARAMS = 88

#: Keys the loop reads from ``CoreOutput.metrics`` (all optional; missing -> None on the bus).
METRIC_KEYS = (
    "angle_to_axis_deg",        # float, estimated-model angle optical axis <-> camera->tip line [deg]
    "angle_to_axis_true_deg",   # float | None, same with the true model (sim only) [deg]
    "focus_distance_m",         # float, camera -> tip distance along the axis [m]
    "in_fov",                   # bool | None, true tip inside the true real-FoV rectangle (sim only)
    "tip_position_est",         # (3,) [m], estimated-model tip position (world)
    "tip_position_true",        # (3,) [m] | None (sim only)
    "camera_pose",              # (8,) unit dual quaternion, vec8 order, estimated model
    "a_hat",                    # (88,) current parameter estimate
    "param_error",              # dict kind -> float | None (sim only)
    "adaptation_updated",       # bool, the adaptation QP ran and changed a_hat this tick
    "measurement_error_deg",    # float | None, angle between measured and predicted line [deg]
    "collision",                # bool, a collision constraint was violated this tick (sim)
)


@dataclass
class CoreOutput:
    """One core step: joint velocities ``q_dot`` (16,) [rad/s or m/s], ``status``, ``metrics``."""

    q_dot: np.ndarray
    status: str = "ok"  # "ok" | "qp_failed"
    metrics: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class ControlCore(Protocol):
    n: int                      # 16: q = [q1 (8, R1 drill); q2 (8, R2 camera)]
    q_dot_max: np.ndarray       # (16,) velocity limits [rad/s or m/s]

    def set_mode(self, mode: str) -> None:
        """``"kinematic"`` (nominal model, no adaptation) or ``"adaptive"``."""
        ...

    def reset_estimate(self) -> None:
        """Reset ``a_hat`` to the nominal parameters (and hold the tip where the new model puts it)."""
        ...

    def reanchor(self) -> None:
        """Hold the tip where it is now: the next ``step`` without a target holds the current tip."""
        ...

    def step(self, t: float, q: np.ndarray, tip_target: np.ndarray | None, tip_velocity: np.ndarray | None,
             measurement: TipResultLike | None, frame_t: float | None) -> CoreOutput:
        """One control tick at time ``t`` [s] with joint positions ``q`` (16,).

        ``tip_target`` (3,) [m] desired tip position, None = hold the current one; ``tip_velocity``
        (3,) [m/s] the target's velocity (feed-forward) with a target, the teleop velocity without
        one, or None; ``measurement`` a new, gated tracker result (None
        when there is none or the supervisor paused adaptation), ``frame_t`` its frame time [s].
        May raise; the loop treats an exception like ``status="qp_failed"``.
        """
        ...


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

    def step(self, t, q, tip_target, tip_velocity, measurement, frame_t) -> CoreOutput:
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
                   "camera_pose": np.array([1.0, 0, 0, 0, 0, *(0.5 * aim)]), "a_hat": self.a_hat.copy(),
                   "param_error": None, "adaptation_updated": adapted, "measurement_error_deg": None,
                   "collision": False}
        if self.fail == "nan":
            q_dot[:] = np.nan
        return CoreOutput(q_dot, "qp_failed" if self.fail == "qp_failed" else "ok", metrics)


def _system():
    try:
        return importlib.import_module("controller.system")
    except ModuleNotFoundError as e:
        if e.name != "controller.system":
            raise
        return None


def make_sim_core() -> ControlCore:
    """``controller.system.make_sim_core()`` if it exists, else :class:`StubCore` (with a warning)."""
    system = _system()
    if system is not None and hasattr(system, "make_sim_core"):
        return system.make_sim_core()
    log.warning("controller.system.make_sim_core not available: using StubCore (fake kinematics, no QP)")
    return StubCore()


def make_sim_driver(dt: float) -> RobotDriver:
    """``controller.system.make_sim_driver(dt)`` if it exists, else an :class:`IntegratorDriver`."""
    system = _system()
    if system is not None and hasattr(system, "make_sim_driver"):
        return system.make_sim_driver(dt)
    log.warning("controller.system.make_sim_driver not available: using IntegratorDriver (q += q_dot dt)")
    return IntegratorDriver(N_JOINTS, dt=dt, realtime=True)


def make_sim_sources(driver: RobotDriver, core: ControlCore):
    """``(tracker, camera)`` from ``controller.system.make_sim_sources`` or synthetic stand-ins."""
    system = _system()
    if system is not None and hasattr(system, "make_sim_sources"):
        return system.make_sim_sources(driver, core)
    from controller.synthetic import NullTracker, SyntheticCamera

    log.warning("controller.system.make_sim_sources not available: synthetic 32 Hz JPEG, no tracker")
    return NullTracker(), SyntheticCamera()
