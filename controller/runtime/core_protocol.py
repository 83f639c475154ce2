"""What the loop needs from a control core: :class:`ControlCore`, its :class:`CoreOutput`, the metric keys.

Importing this module imports neither proxsuite nor numba: the loop, the bus and their tests stay light.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from controller.bus.messages import N_JOINTS, N_PARAMS, State
from controller.control.measurement import TipSample

__all__ = ["N_JOINTS", "N_PARAMS", "METRIC_KEYS", "CoreOutput", "ControlCore"]

#: Keys the loop reads from ``CoreOutput.metrics`` (all optional; missing -> None on the bus): the
#: :class:`~controller.bus.messages.State` fields marked ``metric`` (same name, same unit:
#: ``State.metric_fields()``) and these.
EXTRA_METRIC_KEYS = (
    "a_hat",                    # (88,) current parameter estimate -> ``params``
    "param_error",              # dict kind -> float | None (sim only) -> ``params``
    "tip_pose_est",             # (8,) unit dual quaternion, vec8 order, estimated-model tip pose (world) -> recording
    "tip_pose_true",            # (8,) | None, same with the true model (sim only) -> recording
    "adaptation_updated",       # bool, the adaptation QP ran and changed a_hat this tick
    "collision",                # bool, a collision constraint was violated this tick (sim)
    "drill_tilt_limited",       # bool, the rotation teleop was held at the drill tilt limit this tick
    "task_qp_relaxed",          # bool, the task QP held its violated rows this tick (their recovery was infeasible)
    "frames_est",               # (20, 8) vec8, only in ticks that refresh them -> ``frames``
    "frames_true",              # (20, 8) vec8 | None (sim only), same ticks -> ``frames``
)
METRIC_KEYS = (*State.metric_fields(), *EXTRA_METRIC_KEYS)


@dataclass
class CoreOutput:
    """One core step: joint velocities ``q_dot`` (16,) [rad/s or m/s], ``status``, ``metrics``; ``detail``
    says why a step failed (the solver's status and iterations), for the fault event."""

    q_dot: np.ndarray
    status: str = "ok"  # "ok" | "qp_failed"
    metrics: dict[str, Any] = field(default_factory=dict)
    detail: str = ""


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
             measurement: TipSample | None, frame_t: float | None,
             tip_rotation: np.ndarray | None = None, tip_angular: np.ndarray | None = None) -> CoreOutput:
        """One control tick at time ``t`` [s] with joint positions ``q`` (16,).

        ``tip_target`` (3,) [m] desired tip position, None = hold the current one; ``tip_velocity``
        (3,) [m/s] the target's velocity (feed-forward) with a target, the teleop velocity without
        one, or None; ``measurement`` a new, gated tracker result (None
        when there is none or the supervisor paused adaptation), ``frame_t`` its frame time [s];
        ``tip_rotation`` the drill's rotation target (unit quaternion, world frame), None = hold the
        last one; ``tip_angular`` (3,) [rad/s] the rotation teleop's angular velocity (world frame),
        integrated into the held rotation when there is no ``tip_rotation`` (None: no rotation teleop).
        May raise; the loop treats an exception like ``status="qp_failed"``.
        """
        ...
