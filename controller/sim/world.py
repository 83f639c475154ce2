"""The simulated world of ``fovcam controller --sim`` (and ``fovcam up``): true robots, oracle tracker.

:class:`SimWorld` holds the platform, the true parameters (``platform.mismatch``, or drawn from a rig
file's prior) and the start configuration (the controller builds one from its settings' seed, mismatch
profile and rig file, :mod:`controller.sim.setup`); :class:`SimDriver` integrates the commanded q̇ on the true robots; and
:class:`OracleTrackerSource` projects the true tip through the true camera at 32 Hz of sim time.
The control core (:class:`controller.runtime.core.ControllerCore`) only sees what a real one would.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from controller.control.measurement import TipSample
from controller.control.scenario import initial_configuration
from controller.hardware.interface import JointState
from controller.sim.measurement import oracle_tracker
from controller.sim.platform import SimPlatform
from controller.sim.setup import sim_setup

__all__ = ["SimWorld", "SimDriver", "OracleTrackerSource"]


class SimWorld:
    """Platform, true parameters and start configuration of one simulated session.

    ``rig``: a :class:`~controller.rig.Rig`, a rig file path, or None (the paper's platform, as before
    rig files); the start tip is the rig's circle start, ``centre + (radius, 0, 0)`` [m].
    """

    def __init__(self, seed: int = 0, profile: str = "typical", rig=None):
        self.setup = s = sim_setup(seed, profile, rig)
        self.platform, self.a_true, self.prior, self.workspace = s.platform, s.a_true, s.prior, s.workspace
        self.view = s.view  # the camera's FoV cone and focus band (the rig's)
        self.start_tip = s.circle().position[0]  # where the experiment's circle starts
        self.q0 = initial_configuration(self.platform, self.a_true, self.start_tip, s.q_guess, s.view.focus_distance)


class SimDriver:
    """RobotDriver over :class:`SimPlatform`: integrates the last command over elapsed wall time."""

    def __init__(self, w: SimWorld, dt: float, realtime: bool = True):
        self.sim = SimPlatform(w.platform, w.a_true, w.q0)
        self.dt, self.realtime = dt, realtime
        self.q_dot = np.zeros(16)
        self._t_wall = time.perf_counter()
        self._lock = threading.Lock()

    def read(self) -> JointState:
        with self._lock:
            now = time.perf_counter()
            step = min(now - self._t_wall, 5 * self.dt) if self.realtime else self.dt
            self._t_wall = now
            self.sim.step(self.q_dot, step)
            return JointState(self.sim.t, self.sim.q.copy(), self.q_dot.copy())

    def command(self, q_dot) -> None:
        q_dot = np.asarray(q_dot, dtype=np.float64)
        if q_dot.shape != (16,) or not np.all(np.isfinite(q_dot)):
            raise ValueError(f"q_dot must be a finite (16,) array, got shape {q_dot.shape}")
        with self._lock:
            self.q_dot = q_dot.copy()

    def close(self) -> None:
        self.q_dot = np.zeros(16)


_GARBAGE = ((float("nan"), 0.0), (1e9, -1e9), (float("inf"), 3.0), (5000.0, 0.0))


class OracleTrackerSource:
    """Tracker stand-in: the true tip projected through the true camera at ``rate_hz`` of sim time.

    Fault injection (tests only): if ``fault_file`` is given (the controller's settings take it from
    ``$FOVCAM_SIM_TRACKER_FAULT_FILE``), its content is re-read every 20 ms: ``stall`` delivers no new frame, ``garbage`` delivers frames whose pixel is
    non-finite or off the image (visible, confidence 1); anything else (or no file) is normal.
    """

    def __init__(self, driver: SimDriver, rate_hz: float = 32.0, fault_file=None):
        self.driver, self.period = driver, 1.0 / rate_hz
        self._next, self._latest = 0.0, (None, None)
        self._fault_file = fault_file or None
        self._fault, self._fault_check, self._garbage_i = "", 0.0, 0

    def _fault_mode(self) -> str:
        now = time.monotonic()
        if self._fault_file is not None and now >= self._fault_check:
            self._fault_check = now + 0.02
            try:
                with open(self._fault_file) as f:
                    self._fault = f.read().strip()
            except OSError:
                self._fault = ""
        return self._fault

    def latest(self):
        sim = self.driver.sim
        fault = self._fault_mode() if self._fault_file is not None else ""
        if fault == "stall":
            return self._latest
        if sim.t >= self._next:
            self._next = sim.t + self.period
            if fault == "garbage":
                u, v = _GARBAGE[self._garbage_i % len(_GARBAGE)]
                self._garbage_i += 1
                self._latest = (TipSample(u, v, 1.0, True), sim.t)
                return self._latest
            res = oracle_tracker(sim.true_model())
            tip = TipSample(0.0, 0.0, 0.0, False) if res is None else TipSample(res[0], res[1], res[2], True)
            self._latest = (tip, sim.t)
        return self._latest
