"""Headless experiment: the paper's set-up in one process, faster than real time.

The simulator moves the true robots; the controller sees joint positions and camera measurements
only. Results follow the metric definitions of ``controller/metrics.py`` (Table II).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from controller.constraints import RobotCollision, StageCollision, default_constraints, merge_collision_specs
from controller.hardware.sim import SimPlatform
from controller.measurement import MeasurementPipeline, PipelineOptions, oracle_tracker
from controller.metrics import RunMetrics
from controller.model import evaluate_model
from controller.platform import MISMATCH_PROFILES, make_platform, mismatch
from controller.scenario import Scenario, initial_configuration
from controller.task_control import TaskController
from controller.commands import circle

__all__ = ["ExperimentConfig", "KinematicController", "run_experiment", "CONTROLLERS"]

CONTROLLERS = ("kinematic", "adaptive")


@dataclass(frozen=True)
class ExperimentConfig:
    controller: str = "kinematic"
    duration: float = 60.0  # s
    seed: int = 0
    mismatch: str = "typical"
    rate: float = 250.0  # Hz
    pipeline: PipelineOptions = field(default_factory=PipelineOptions)
    tracker: str = "oracle"
    neutral: str = "centre"
    keep_series: bool = True

    def __post_init__(self):
        if self.controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {CONTROLLERS}, got {self.controller!r}")
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration must be > 0 s, got {self.duration}")
        if not (np.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f"rate must be > 0 Hz, got {self.rate}")
        if self.mismatch not in MISMATCH_PROFILES:
            raise ValueError(f"mismatch must be one of {sorted(MISMATCH_PROFILES)}, got {self.mismatch!r}")
        if self.tracker not in ("oracle", "unet"):
            raise ValueError(f"tracker must be 'oracle' or 'unet', got {self.tracker!r}")


class KinematicController:
    """The paper's "existing" controller: the task QP on a fixed estimated model â."""

    mode = "kinematic"

    def __init__(self, platform, a_hat, scenario: Scenario, constraints=None):
        self.platform = platform
        self.a_hat = np.asarray(a_hat, dtype=np.float64).copy()
        self.scenario = scenario
        self.task = TaskController(platform, constraints or default_constraints(platform))

    def step(self, t: float, q: np.ndarray, measurement=None):
        model = evaluate_model(self.platform, q, self.a_hat)
        res = self.task.step(model, self.scenario.target(t, model))
        return res, model


def make_controller(name: str, platform, a_hat, scenario, **kw):
    if name == "kinematic":
        return KinematicController(platform, a_hat, scenario)
    from controller.adaptation import AdaptiveController

    return AdaptiveController(platform, a_hat, scenario, **kw)


def make_tracker(name: str, seed: int):
    if name == "oracle":
        return oracle_tracker
    from controller.tracker_bridge import unet_tracker

    return unet_tracker(seed)


def _record_tick(rec, k, t, q, q_dot, status, true_model, est, meas, ctrl, metrics) -> None:
    """Write one tick to an MCAP run (joint states and FoV metrics every tick, poses at 50 Hz)."""
    from controller.recording import pose_in_frame

    rec.write("/joint_states", t, {"t": t, "position": q.tolist(), "velocity": q_dot.tolist()})
    rec.write("/fov_metrics", t, {
        "t": t, "in_fov": bool(metrics.last_in_fov), "angle_to_axis_deg": metrics.last_est_angle_deg,
        "angle_to_axis_true_deg": metrics.last_angle_deg, "collision": bool(metrics.last_collision),
        "qp_failures": metrics.qp_failures, "qp_status": status})
    if k % 5 == 0:
        rec.write("/tip/pose_est", t, pose_in_frame(t, est.pose(0)))
        rec.write("/tip/pose_true", t, pose_in_frame(t, true_model.pose(0)))
        rec.write("/camera/pose", t, pose_in_frame(t, est.pose(1)))
    if meas is not None:
        rec.write("/tracker", t, {"t": t, "u": meas.u, "v": meas.v, "confidence": meas.confidence,
                                   "frame_t": meas.frame_t})
        if hasattr(ctrl, "updates"):
            rec.write("/params", t, {"t": t, "a_hat": ctrl.a_hat.tolist()})


def run_experiment(cfg: ExperimentConfig, progress=None, recorder=None) -> dict:
    """Run one experiment; returns the JSON dict (and ``series`` when ``keep_series``).

    ``recorder``: an optional :class:`controller.recording.Recorder`; the run is written to it and
    finished with the same summary metrics this function returns (``fovcam runs show`` prints them).
    """
    platform = make_platform()
    a_true = mismatch(cfg.seed, cfg.mismatch, platform)
    a_hat0 = platform.a_nominal.copy()
    traj = circle(duration=cfg.duration)
    q0 = initial_configuration(platform, a_true, traj.position[0])
    est0 = evaluate_model(platform, q0, a_hat0)
    scenario = Scenario(traj, est0.pose(0)[:4].copy(), est0.translation(1).copy(), cfg.neutral)
    ctrl = make_controller(cfg.controller, platform, a_hat0, scenario)
    if cfg.keep_series and hasattr(ctrl, "_a_true_for_series"):
        ctrl._a_true_for_series = a_true  # sim only: parameter error over time for the figure
    sim = SimPlatform(platform, a_true, q0)
    pipeline = MeasurementPipeline(cfg.pipeline, make_tracker(cfg.tracker, cfg.seed), seed=cfg.seed + 1000)
    metrics = RunMetrics(keep_series=cfg.keep_series)
    collision_spec = merge_collision_specs([StageCollision(platform), RobotCollision()])
    dt = 1.0 / cfg.rate
    n_ticks = int(round(cfg.duration * cfg.rate))
    wall0 = time.perf_counter()
    for k in range(n_ticks):
        t = k * dt
        q = sim.q.copy()
        meas = pipeline.poll(t, q, sim.true_model)
        c0 = time.perf_counter()
        res, est = ctrl.step(t, q, meas)
        cycle = time.perf_counter() - c0
        true_model = sim.true_model()
        metrics.add(t, true_model, est, res.status, ctrl.task.last_rows,
                    true_model.collision_rows(collision_spec)[0], cycle)
        if recorder is not None:
            _record_tick(recorder, k, t, q, res.q_dot, res.status, true_model, est, meas, ctrl, metrics)
        sim.step(res.q_dot, dt)
        if progress is not None and k % int(cfg.rate) == 0:
            progress(t)
    wall = time.perf_counter() - wall0
    out = {
        "controller": cfg.controller,
        "seed": cfg.seed,
        "mismatch": cfg.mismatch,
        "tracker": cfg.tracker,
        "neutral": cfg.neutral,
        "duration_s": cfg.duration,
        "rate_hz": cfg.rate,
        **metrics.summary(),
        "realtime_factor": cfg.duration / wall,
        "wall_s": wall,
        "pipeline": {**asdict(cfg.pipeline), "frames": pipeline.frames, "dropped": pipeline.dropped,
                     "not_visible": pipeline.not_visible},
    }
    if hasattr(ctrl, "report"):
        out.update(ctrl.report(a_true))
    if recorder is not None:
        summary = {k: v for k, v in out.items() if k not in ("pipeline", "parameter_error")}
        out["run_id"] = recorder.run_id
        recorder.finish(summary)
    if cfg.keep_series:
        out["series"] = metrics.series
        if hasattr(ctrl, "series"):
            out["series"].update(ctrl.series)
    return out
