"""Driver-side protocols: the robot (:class:`RobotDriver`) and the console feed (:class:`FeedSource`).

Units: joint positions [rad] (revolute) or [m] (prismatic), velocities per second, times [s].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


class DriverError(RuntimeError):
    """The driver cannot provide a fresh joint state or accept a command (the loop commands zero)."""


@dataclass
class JointState:
    """Joint state at time ``t`` [s]: ``q`` (n,) and ``q_dot`` (n,)."""

    t: float
    q: np.ndarray
    q_dot: np.ndarray


@runtime_checkable
class RobotDriver(Protocol):
    """What the loop needs from a robot (or simulator)."""

    def read(self) -> JointState:
        """Latest joint state; raise :class:`DriverError` if none is available or it is stale."""
        ...

    def command(self, q_dot: np.ndarray) -> None:
        """Send joint velocities (n,) to hold until the next command."""
        ...

    def close(self) -> None:
        """Command zero and release resources."""
        ...


@dataclass
class JpegFrame:
    """One JPEG-encoded frame of the console feed; ``t_sim`` [s] on the controller clock, ``t_wall``
    Unix time [s]. (A raw camera image for the tracker is :class:`controller.hardware.camera.Frame`.)"""

    seq: int
    t_sim: float
    t_wall: float
    width: int
    height: int
    jpeg: bytes


class FeedSource(Protocol):
    """The console's camera feed: what the loop publishes on ``camera/jpeg``."""

    def latest(self) -> JpegFrame | None:
        """The newest frame (the loop publishes it when ``seq`` changes)."""
        ...
