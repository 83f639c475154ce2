"""The tip measurement: what a tracker reports and what the adaptation consumes.

:class:`TipSample` is one tracker result as every source delivers it (sim oracle, U-Net thread,
vision process); :class:`Measurement` is a sample bound to its frame time and the joint positions
at capture, the input of the adaptation update.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

__all__ = ["Measurement", "TipSample", "TrackerSource"]


class TipSample(NamedTuple):
    """A tracker result as the loop's sources deliver it: pixel (u, v) [px], confidence, visible, and the
    shaft keypoint's pixel (u_s, v_s) [px] where the tracker gives one (the sim oracle with a second
    keypoint, ``controller.control.shaft_keypoint``; None otherwise)."""

    u: float
    v: float
    confidence: float
    visible: bool
    shaft: tuple[float, float] | None = None


class Measurement(NamedTuple):
    """Tracker output: centre-adjusted pixel (u, v) [px], confidence in [0, 1], capture time [s],
    the joint positions (16,) at capture time, and the shaft keypoint's centre-adjusted pixel
    (u_s, v_s) [px] or None (tip only)."""

    u: float
    v: float
    confidence: float
    frame_t: float
    q: np.ndarray
    shaft: tuple[float, float] | None = None


class TrackerSource(Protocol):
    """What the loop polls every tick (it never waits): the sim oracle, the U-Net thread, the vision process."""

    def latest(self) -> tuple[TipSample | None, float | None]:
        """Newest tip sample and the time [s] of the camera frame it came from (``(None, None)`` before the first)."""
        ...
