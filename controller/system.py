"""The real control core and the simulated platform for ``fovcam controller --sim`` (and ``fovcam up``).

:class:`SimCore` implements :class:`controller.core.ControlCore` with the task QP and the
adaptation QP of :mod:`controller.experiment` / :mod:`controller.adaptation`. The simulated world
(true parameters from ``platform.mismatch``; ``FOVCAM_SIM_SEED``, default 0, and
``FOVCAM_SIM_MISMATCH``, default ``typical``) is shared by the driver (true robots), the oracle
tracker (true tip through the true camera, 32 Hz of sim time) and, for sim-only metrics, the core.
"""

from __future__ import annotations

import collections
import math
import os
import threading
import time

import numpy as np

from controller import camera, dq
from controller.adaptation import AdaptiveController, parameter_error_by_kind
from controller.constraints import RobotCollision, StageCollision, merge_collision_specs
from controller.core import CoreOutput
from controller.hardware.interface import JointState
from controller.hardware.sim import SimPlatform
from controller.measurement import Measurement, TipSample, oracle_tracker
from controller.model import evaluate_model
from controller.platform import TIP_CIRCLE_RADIUS, TIP_CIRCLE_Z, make_platform, mismatch
from controller.scenario import Scenario, initial_configuration
from controller.approach import limit_tip_error
from controller.commands import Trajectory, TrajectoryLimits, Workspace

__all__ = ["SimWorld", "SimCore", "SimDriver", "OracleTrackerSource", "make_sim_core", "make_sim_driver",
           "make_sim_sources", "world", "TRACKER_FAULT_ENV"]


FRAME_EVERY = 8  # publish frame poses every 8th tick (31 Hz at 250 Hz)


def model_frames(*models) -> np.ndarray:
    """(20 k, 8) poses for the console, 20 per model: per branch its base, frames 1..8 and effector
    (vec8). All models in one batched conversion (this runs at ≤ 31 Hz inside a 250 Hz tick)."""
    kins = [k for m in models for k in m.kin]
    R = np.concatenate([np.concatenate([k.frames_R, k.R_x[None]]) for k in kins])
    p = np.concatenate([np.concatenate([k.frames_p, k.t[None]]) for k in kins])
    return dq.from_rt(dq.from_rotation_matrix(R), p)


class SimWorld:
    """Platform, true parameters and start configuration of one simulated session."""

    def __init__(self, seed: int = 0, profile: str = "typical"):
        self.platform = make_platform()
        self.a_true = mismatch(seed, profile, self.platform)
        self.start_tip = np.array([TIP_CIRCLE_RADIUS, 0.0, TIP_CIRCLE_Z])
        self.q0 = initial_configuration(self.platform, self.a_true, self.start_tip)


_WORLD: SimWorld | None = None
_WORLD_LOCK = threading.Lock()


def world() -> SimWorld:
    """The process's simulated world (created on first use from the environment)."""
    global _WORLD
    with _WORLD_LOCK:
        if _WORLD is None:
            _WORLD = SimWorld(int(os.environ.get("FOVCAM_SIM_SEED", "0")), os.environ.get("FOVCAM_SIM_MISMATCH", "typical"))
        return _WORLD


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


TRACKER_FAULT_ENV = "FOVCAM_SIM_TRACKER_FAULT_FILE"
_GARBAGE = ((float("nan"), 0.0), (1e9, -1e9), (float("inf"), 3.0), (5000.0, 0.0))


class OracleTrackerSource:
    """Tracker stand-in: the true tip projected through the true camera at ``rate_hz`` of sim time.

    Fault injection (tests only): if ``$FOVCAM_SIM_TRACKER_FAULT_FILE`` names a file, its content is
    re-read every 20 ms: ``stall`` delivers no new frame, ``garbage`` delivers frames whose pixel is
    non-finite or off the image (visible, confidence 1); anything else (or no file) is normal.
    """

    def __init__(self, driver: SimDriver, rate_hz: float = 32.0):
        self.driver, self.period = driver, 1.0 / rate_hz
        self._next, self._latest = 0.0, (None, None)
        self._fault_file = os.environ.get(TRACKER_FAULT_ENV) or None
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


class SimCore:
    """Task QP every tick, adaptation on each gated measurement (mode "adaptive").

    An adaptation update is spread over two ticks (:meth:`AdaptiveController.prepare` in the tick
    after the frame's result arrives, ``complete`` in the next), so that no 4 ms tick carries the
    whole update; the headless experiment runs both halves in one tick.
    """

    n = 16

    def __init__(self, w: SimWorld, mode: str = "adaptive", true_metrics: bool = True,
                 workspace: Workspace | None = None, limits: TrajectoryLimits | None = None):
        P = w.platform
        self.workspace, self.max_tip_speed = workspace or Workspace(), (limits or TrajectoryLimits()).max_speed
        self.w, self.q_dot_max, self.q_min, self.q_max = w, P.q_dot_max, P.q_min, P.q_max
        est0 = evaluate_model(P, w.q0, P.a_nominal)
        hold = Trajectory(np.array([0.0, 1.0]), np.stack([est0.translation(0)] * 2))
        self.scenario = Scenario(hold, est0.pose(0)[:4].copy(), est0.translation(1).copy())
        self.ctrl = AdaptiveController(P, P.a_nominal, self.scenario)
        self._queued: Measurement | None = None  # newest new measurement, not yet prepared
        self._prepared = None  # a PreparedUpdate to complete in the next tick
        self.mode = "kinematic"
        self.set_mode(mode)
        self.true_metrics = true_metrics
        self._collision_spec = merge_collision_specs([StageCollision(P), RobotCollision()])
        self._q_hist: collections.deque = collections.deque(maxlen=256)
        self._tick = 0
        self._frames: dict[str, np.ndarray] = {}
        self._hold: np.ndarray | None = None
        self._last_t = None

    def warm_up(self) -> None:
        """Run every compute path once on a throwaway controller (numba kernels loaded, both QPs
        built, telemetry conversions) so the loop's first timed ticks cost what later ones do.
        Nothing of this core's state changes."""
        P, q = self.w.platform, self.w.q0
        ctrl = AdaptiveController(P, P.a_nominal, self.scenario)
        model = evaluate_model(P, q, P.a_nominal)
        ctrl.task.step(model, self.scenario.target(0.0, model))
        uv = camera.project_camera(camera.camera_point(model.rotation_matrix(1), model.translation(1),
                                                       model.translation(0)))
        if uv is not None:
            ctrl.adapt(0.0, q, Measurement(uv[0] + 1.0, uv[1], 1.0, 0.0, q))
        tm = evaluate_model(P, q, self.w.a_true)
        tm.collision_rows(self._collision_spec)
        model_frames(model, tm)
        parameter_error_by_kind(P.a_nominal, self.w.a_true)

    def set_mode(self, mode: str) -> None:
        if mode not in ("kinematic", "adaptive"):
            raise ValueError(f"mode must be kinematic|adaptive, got {mode!r}")
        self.mode = mode
        self._queued = self._prepared = None  # an update in flight belongs to the old mode

    def reset_estimate(self) -> None:
        self.ctrl.reset_estimate()
        self.reanchor()

    def reanchor(self) -> None:
        """Hold the tip where the (current) estimated model puts it: nothing moves until a target does."""
        self._hold = None

    def _q_at(self, frame_t: float) -> np.ndarray:
        best = min(self._q_hist, key=lambda tq: abs(tq[0] - frame_t))
        return best[1]

    def step(self, t, q, tip_target, tip_velocity, measurement, frame_t) -> CoreOutput:
        q = np.asarray(q, dtype=np.float64)
        self._q_hist.append((t, q.copy()))
        dt = 0.0 if self._last_t is None else max(0.0, t - self._last_t)
        self._last_t = t
        ctrl = self.ctrl
        updated = False
        if (self.mode == "adaptive" and measurement is not None and frame_t is not None and measurement.visible
                and ctrl.take_frame(frame_t)):  # before the q lookup: only new frames need it
            self._queued = Measurement(measurement.u, measurement.v, measurement.confidence, frame_t,
                                       self._q_at(frame_t))
        # one half of an adaptation update per tick (~0.5 ms each, not ~1 ms in one tick): finish the
        # prepared one, else prepare the newest queued measurement; the task QP below uses â as it is
        if self._prepared is not None:
            updated = ctrl.complete(t, q, self._prepared)
            self._prepared = None
        elif self._queued is not None:
            self._prepared = ctrl.prepare(t, self._queued)
            self._queued = None
        model = evaluate_model(self.w.platform, q, ctrl.a_hat)
        t_hat = model.translation(0)
        v = np.zeros(3) if tip_velocity is None else np.asarray(tip_velocity, dtype=np.float64)
        eta, v_max = ctrl.task.gains.eta_q, self.max_tip_speed
        if tip_target is not None:  # tip_velocity is then the target's velocity (feed-forward)
            self._hold = self.workspace.clamp(tip_target)
        elif self._hold is None:
            self._hold = t_hat.copy()
        if tip_target is None:  # teleop integrates its velocity into the target, which never runs
            # more than the cap's worth of error ahead of the tip, nor out of the workspace
            ahead = self._hold + v * dt - t_hat
            n = float(np.linalg.norm(ahead))
            self._hold = self.workspace.clamp(t_hat + (ahead * (v_max / eta / n) if n > v_max / eta else ahead))
        # the last guard: whatever moved the target or the model, the tip is never asked to go faster
        t1, v, _ = limit_tip_error(t_hat, self._hold, v, eta, v_max)
        target = self.scenario.target(0.0, model)._replace(t1=t1, t1_dot=v, t2_dot=v)
        res = ctrl.task.step(model, target)
        metrics = self._metrics(model, q, updated)
        return CoreOutput(res.q_dot, "ok" if res.status == "solved" else "qp_failed", metrics)

    def _metrics(self, est, q, updated) -> dict:
        ctrl = self.ctrl
        self._tick += 1
        refresh = self._tick % FRAME_EVERY == 1  # the console's 3D view updates at ≤ 30 Hz
        p_c = camera.camera_point(est.rotation_matrix(1), est.translation(1), est.translation(0))
        if refresh and not self.true_metrics:
            self._frames["frames_est"] = model_frames(est)
        out = {
            "tip_pixel_est": camera.project_camera(p_c),
            "angle_to_axis_deg": math.degrees(camera.angle_of(p_c)),
            "focus_distance_m": math.sqrt(float(p_c @ p_c)),
            "tip_position_est": est.translation(0).copy(),
            "camera_pose": est.pose(1).copy(),
            "a_hat": ctrl.a_hat.copy(),
            "adaptation_updated": bool(updated),
            "measurement_error_deg": None if ctrl.last_error_rad is None else math.degrees(ctrl.last_error_rad),
        }
        if self.true_metrics:
            tm = evaluate_model(self.w.platform, q, self.w.a_true)
            p_t = camera.camera_point(tm.rotation_matrix(1), tm.translation(1), tm.translation(0))
            if refresh:
                both = model_frames(est, tm)
                self._frames["frames_est"], self._frames["frames_true"] = both[:20], both[20:]
            out.update({
                "frames_true": self._frames.get("frames_true"),
                "camera_pose_true": tm.pose(1).copy(),
                "tip_pixel_true": camera.project_camera(p_t),
                "angle_to_axis_true_deg": math.degrees(camera.angle_of(p_t)),
                "in_fov": camera.in_real_fov(camera.project_camera(p_t)),
                "tip_position_true": tm.translation(0).copy(),
                "param_error": parameter_error_by_kind(ctrl.a_hat, self.w.a_true) if updated else None,
                "collision": bool(tm.collision_rows(self._collision_spec)[0].min() < 0),
            })
        out["frames_est"] = self._frames.get("frames_est")
        return out


def make_sim_core() -> SimCore:
    return SimCore(world())


def make_sim_driver(dt: float) -> SimDriver:
    return SimDriver(world(), dt)


CAMERAS = ("synthetic", "render", "unet")


def make_sim_sources(driver, core):
    """(tracker, camera) by ``$FOVCAM_SIM_CAMERA``:

    - ``synthetic`` (default): oracle tracker (true tip through the true camera, 32 Hz) and a light
      synthetic JPEG test pattern for the console;
    - ``render``: oracle tracker and the rendered microscope view (child process);
    - ``unet``: the rendered view, and the U-Net's tip pixels drive the adaptation.
    """
    mode = os.environ.get("FOVCAM_SIM_CAMERA", "synthetic")
    if mode not in CAMERAS:
        raise ValueError(f"FOVCAM_SIM_CAMERA must be one of {CAMERAS}, got {mode!r}")
    if mode == "synthetic":
        from controller.synthetic import SyntheticCamera

        return OracleTrackerSource(driver), SyntheticCamera()
    from controller.sim_vision import VisionProcess

    w = world()
    vision = VisionProcess(driver, w.platform, w.a_true, tracker=mode == "unet")
    return (vision.tracker() if mode == "unet" else OracleTrackerSource(driver)), vision
