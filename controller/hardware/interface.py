"""Driver-side protocols: robot joints, and the tracker / camera sources the loop polls.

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


class TipResultLike(Protocol):
    """Duck type of the tracker's result: centre-adjusted pixel [px], confidence in [0, 1]."""

    u: float | None
    v: float | None
    confidence: float
    visible: bool


class TrackerSource(Protocol):
    def latest(self) -> tuple[TipResultLike | None, float | None]:
        """Newest tip measurement and the time [s] of the camera frame it came from."""
        ...


@dataclass
class Frame:
    """One JPEG camera frame; ``t_sim`` [s] on the controller clock, ``t_wall`` Unix time [s]."""

    seq: int
    t_sim: float
    t_wall: float
    width: int
    height: int
    jpeg: bytes


class CameraSource(Protocol):
    def latest(self) -> Frame | None:
        """The newest frame (the loop publishes it when ``seq`` changes)."""
        ...
