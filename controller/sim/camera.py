"""A camera source that renders what the true simulated camera sees (see :mod:`controller.hardware.camera`)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from controller.hardware.camera import Frame

__all__ = ["SimCamera", "scaled_intrinsics"]


def scaled_intrinsics(K, scale: float):
    """``K`` (:class:`~controller.kinematics.camera.Intrinsics`) for an image ``scale`` times the size, the
    same field of view and lens: every length in pixels times ``scale`` (sizes rounded down); the
    distortion coefficients (normalised coordinates) stay."""
    from dataclasses import replace

    return replace(K, width=int(K.width * scale), height=int(K.height * scale), fx=K.fx * scale, fy=K.fy * scale,
                   cx=K.cx * scale, cy=K.cy * scale, fov_width=int(K.fov_width * scale),
                   fov_height=int(K.fov_height * scale))


class SimCamera:
    """Renders what the true camera sees, at ``rate_hz`` of *sim* time (default 32 Hz).

    Args:
        poses: ``t -> (x_cam, x_tip)`` true poses (unit dual quaternions) at sim time t [s].
        clock: sim-time source [s]; default: monotonic wall time since construction (real time).
        rate_hz: frame rate in sim time; frame k is taken at ``t_k = k / rate_hz``.
        seed: texture/noise bank and per-frame appearance seed; ``surface_z``: specimen height [m]
            (None: 15 mm below the tip).
    ``read`` waits (sleeping in ≤ 2 ms steps) until ``clock() ≥ t_k`` for the next k; if the clock
    already passed several ticks it renders the latest due tick (frames are dropped, never queued).
    """

    def __init__(self, poses: Callable[[float], tuple[np.ndarray, np.ndarray]],
                 clock: Callable[[], float] | None = None, rate_hz: float = 32.0, seed: int = 0,
                 surface_z: float | None = None, n_textures: int = 4) -> None:
        from controller.tracker.render import Style, TextureBank

        self.poses, self.rate = poses, float(rate_hz)
        t0 = time.monotonic()
        self.clock = clock or (lambda: time.monotonic() - t0)
        self.bank = TextureBank.get(seed + 7919, n_textures)
        self.rng = np.random.default_rng(seed)
        self.style = Style.random(self.rng, n_textures)  # one appearance per session
        self.surface_z = surface_z
        self._next = 0
        self._closed = threading.Event()

    def render_at(self, t: float, index: int = 0) -> Frame:
        """Render the frame at sim time t [s] (no waiting)."""
        from controller.tracker.render import render_scene

        x_cam, x_tip = self.poses(t)
        img, uv = render_scene(x_cam, x_tip, self.style, self.bank, surface_z=self.surface_z, rng=self.rng)
        return Frame(img, float(t), index, uv)

    def read(self, timeout: float | None = None) -> Frame | None:
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self._closed.is_set():
            now = self.clock()
            due = int(np.floor(now * self.rate + 1e-9))
            if due >= self._next:
                k = due
                self._next = k + 1
                return self.render_at(k / self.rate, k)
            if deadline is not None and time.monotonic() >= deadline:
                return None
            self._closed.wait(min(0.002, max((self._next / self.rate - now), 0.0)))
        return None

    def close(self) -> None:
        self._closed.set()
