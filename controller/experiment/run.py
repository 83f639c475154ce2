"""Headless experiment: the paper's set-up in one process, faster than real time.

The simulator moves the true robots; the controller core — the same
:class:`~controller.runtime.core.ControllerCore` the live loop runs, with each adaptation update
whole in the tick its measurement arrives — sees joint positions and camera measurements only. Results follow the metric definitions of ``controller/control/fov_metrics.py`` (Table II).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from functools import partial

import numpy as np

from controller.bus.messages import FRAMES_HZ
from controller.control.adaptation_gains import parameter_error_by_kind
from controller.control.adaptation_subset import ADAPT_SUBSETS, adapted_mask
from controller.control.constraints import collision_spec
from controller.control.fov_metrics import RunMetrics
from controller.control.measurement import TipSample
from controller.control.neutral_view import AutoNeutralView
from controller.control.scenario import initial_configuration
from controller.control.shaft_keypoint import SHAFT_DISTANCE_M
from controller.experiment._truth_kernels import true_views
from controller.kinematics import camera
from controller.kinematics.platform import MISMATCH_PROFILES
from controller.runtime.core import ControllerCore, model_frames
from controller.runtime.run_writer import write_tick
from controller.sim.measurement import MeasurementPipeline, PipelineOptions, oracle_tracker
from controller.sim.platform import SimPlatform
from controller.sim.setup import sim_setup
from controller.sim.unet_tracker import RENDER_MODES
from controller.sim.vibration import CameraVibration

__all__ = ["ExperimentConfig", "run_experiment", "CONTROLLERS"]

CONTROLLERS = ("kinematic", "adaptive")


@dataclass(frozen=True)
class ExperimentConfig:
    controller: str = "kinematic"
    duration: float = 60.0  # s
    seed: int = 0
    mismatch: str = "typical"
    mismatch_scale: float = 1.0  # × the profile's errors and the adaptation's prior (sim_setup)
    rate: float = 250.0  # Hz
    pipeline: PipelineOptions = field(default_factory=PipelineOptions)
    tracker: str = "oracle"
    backgrounds: str = "procedural"  # the rendered specimen with --tracker unet: "procedural" or "photos"
    render: str = "window"  # with --tracker unet: what is rendered (sim.unet_tracker.RENDER_MODES)
    neutral: str = "centre"
    keep_series: bool = True
    rig: str | None = None  # a rig file (rigs/*.toml); None: the paper's platform (make_platform())
    true_focal_error: float = 0.0  # the true camera's fx, fy = nominal × (1 + this)
    true_k1: float = 0.0  # the true camera's plumb-bob k1 (k2 = p1 = p2 = k3 = 0)
    controller_intrinsics: str | None = None  # camera_info YAML the controller uses; None: the nominal pinhole
    adapt_intrinsics: bool = False  # the adaptive controller also estimates focal scale and principal point
    second_keypoint: bool = False  # the oracle also reports the shaft point's pixel; the adaptation uses both
    shaft_distance: float = SHAFT_DISTANCE_M  # [m] the shaft keypoint behind the tip (with second_keypoint)
    adapt: str = "all"  # the parameters the adaptive controller adapts (adaptation_subset.ADAPT_SUBSETS)
    observability_every: int = 0  # > 0: the observability of every N-th update's measurement (observability.py)
    vibration_m: float = 0.0  # camera-mount vibration amplitude [m] (true camera only; sim.vibration)
    vibration_hz: float = 10.0  # its frequency [Hz]

    def __post_init__(self):
        if self.controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {CONTROLLERS}, got {self.controller!r}")
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration must be > 0 s, got {self.duration}")
        if not (np.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f"rate must be > 0 Hz, got {self.rate}")
        if not (math.isfinite(self.mismatch_scale) and 0 < self.mismatch_scale <= 10):
            raise ValueError(f"mismatch scale must be in (0, 10], got {self.mismatch_scale}")
        if self.mismatch not in MISMATCH_PROFILES:
            raise ValueError(f"mismatch must be one of {sorted(MISMATCH_PROFILES)}, got {self.mismatch!r}")
        if self.tracker not in ("oracle", "unet"):
            raise ValueError(f"tracker must be 'oracle' or 'unet', got {self.tracker!r}")
        if not (math.isfinite(self.true_focal_error) and -0.5 < self.true_focal_error < 0.5):
            raise ValueError(f"true focal error must be in (-0.5, 0.5), got {self.true_focal_error}")
        if not (math.isfinite(self.true_k1) and abs(self.true_k1) <= 1):
            raise ValueError(f"true k1 must be in [-1, 1], got {self.true_k1}")
        if self.backgrounds not in ("procedural", "photos"):
            raise ValueError(f"backgrounds must be 'procedural' or 'photos', got {self.backgrounds!r}")
        if self.render not in RENDER_MODES:
            raise ValueError(f"render must be one of {RENDER_MODES}, got {self.render!r}")
        if self.tracker != "oracle" and (self.true_focal_error or self.true_k1):
            raise ValueError("a true camera other than the nominal one needs tracker 'oracle'")
        if self.second_keypoint and self.tracker != "oracle":
            raise ValueError(f"second keypoint needs tracker 'oracle' (the U-Net gives the tip only), got {self.tracker!r}")
        if not (math.isfinite(self.shaft_distance) and 0 < self.shaft_distance <= 0.05):
            raise ValueError(f"shaft distance must be in (0, 0.05] m, got {self.shaft_distance}")
        if self.adapt not in ADAPT_SUBSETS:
            raise ValueError(f"adapt must be one of {ADAPT_SUBSETS}, got {self.adapt!r}")
        if not (isinstance(self.observability_every, int) and self.observability_every >= 0):
            raise ValueError(f"observability_every must be an integer ≥ 0, got {self.observability_every!r}")
        if not (math.isfinite(self.pipeline.rate_hz) and self.pipeline.rate_hz <= self.rate):
            raise ValueError(f"tracker rate must be at most the control rate {self.rate:g} Hz, "
                             f"got {self.pipeline.rate_hz}")
        CameraVibration(self.vibration_m, self.vibration_hz)  # validates amplitude and frequency (one line)
        if self.tracker != "oracle" and self.vibration_m:
            raise ValueError("camera vibration needs tracker 'oracle'")

    @property
    def vibration(self) -> CameraVibration:
        return CameraVibration(self.vibration_m, self.vibration_hz)


def experiment_cameras(cfg: ExperimentConfig) -> tuple[camera.Intrinsics, camera.Intrinsics]:
    """The true camera and the controller's camera model of an experiment.

    True: the nominal camera (the rig's ``[camera]``, else ``DEFAULT_INTRINSICS``) with fx, fy ×
    ``(1 + true_focal_error)`` and plumb-bob ``k1 = true_k1``. The controller's: ``controller_intrinsics`` (a
    camera_info YAML, the nominal real-FoV rectangle) or the nominal camera.

    Raises:
        CameraInfoError: a ``controller_intrinsics`` file that does not read (one line).
        RigFileError: the rig's ``[camera]`` does not read (one line).
    """
    if cfg.rig is None:
        nominal = camera.DEFAULT_INTRINSICS
    else:
        from controller.rig.camera_view import read_camera_view

        nominal = read_camera_view(cfg.rig)[0]
    true = camera.perturbed(nominal, cfg.true_focal_error, cfg.true_k1)
    if cfg.controller_intrinsics is None:
        return true, nominal
    from controller.rig.camera_info import intrinsics_from_camera_info, load_camera_info

    info = load_camera_info(cfg.controller_intrinsics)
    return true, intrinsics_from_camera_info(info, nominal.fov_width, nominal.fov_height)


def make_tracker(name: str, seed: int, true_camera: camera.Intrinsics = camera.DEFAULT_INTRINSICS,
                 backgrounds: str = "procedural", weights=None, shaft_distance: float | None = None,
                 render: str = "window", focus_m: float = camera.FOCUS_DISTANCE_M):
    """The experiment's tracker: the oracle, or the U-Net (``weights``: the rig's ``tracker_weights``; None: shipped;
    ``render``: what is rendered for it, :mod:`controller.sim.unet_tracker`; ``focus_m``: the camera's focus
    distance [m] its frames are sharp at).

    ``shaft_distance`` [m]: the oracle also reports the shaft keypoint that far behind the tip (oracle only).
    """
    if name == "oracle":
        if shaft_distance is not None:
            return partial(oracle_tracker, intrinsics=true_camera, shaft_distance=shaft_distance)
        return partial(oracle_tracker, intrinsics=true_camera)
    if shaft_distance is not None:
        raise ValueError("second keypoint needs tracker 'oracle' (the U-Net gives the tip only)")
    from controller.sim.unet_tracker import unet_tracker

    return unet_tracker(seed, weights=None if weights is None else str(weights), backgrounds=backgrounds, render=render,
                        focus_m=focus_m, K=true_camera)


def _record_tick(rec, k, t, rate, q, q_dot, progress, true_model, est, tip, frame_t, ctrl, a_true, updated,
                 metrics) -> None:
    """Write one tick to an MCAP run through the live loop's writer (same channels and payloads)."""
    p_c = camera.camera_point(est.rotation_matrix(1), est.translation(1), est.translation(0))
    # the frame poses at the live core's rate (FRAMES_HZ of controller time): transform tree and scene
    due = k == 0 or math.floor(k * FRAMES_HZ / rate) != math.floor((k - 1) * FRAMES_HZ / rate)
    frames = model_frames(est, true_model) if due else None
    write_tick(rec, k, t, q, q_dot, {
        "angle_to_axis_deg": metrics.last_est_angle_deg, "angle_to_axis_true_deg": metrics.last_angle_deg,
        "in_fov": metrics.last_in_fov, "focus_distance_m": math.sqrt(float(p_c @ p_c)),
        "collision": metrics.last_collision, "qp_failures": metrics.qp_failures, "progress": progress,
        "measurement_error_deg": None if ctrl.last_error_rad is None else math.degrees(ctrl.last_error_rad),
        "motion": "running"}, tip_pose_est=est.pose(0), tip_pose_true=true_model.pose(0), camera_pose=est.pose(1),
        tip=tip, frame_t=frame_t, tip_pixel_est=camera.project_camera(p_c, ctrl.K),
        frames_est=None if frames is None else frames[:20], frames_true=None if frames is None else frames[20:],
        a_hat=ctrl.a_hat if updated else None,
        error=parameter_error_by_kind(ctrl.a_hat, a_true) if updated else None)


def _chain_spec(platform) -> tuple:
    """(joint types, joint columns) of R1's chain, then of R2's, for :func:`true_views`."""
    c1, c2 = platform.r1.chain, platform.r2.chain
    return c1.joint_types, c1.joint_columns, c2.joint_types, c2.joint_columns


def run_experiment(cfg: ExperimentConfig, progress=None, recorder=None) -> dict:
    """Run one experiment; returns the JSON dict (and ``series`` when ``keep_series``).

    ``recorder``: an optional :class:`controller.runtime.recording.Recorder`; the run is written to it and
    finished with the same summary metrics this function returns (``fovcam runs show`` prints them).
    """
    true_camera, controller_camera = experiment_cameras(cfg)
    setup = sim_setup(cfg.seed, cfg.mismatch, cfg.rig, cfg.mismatch_scale)
    platform, a_true = setup.platform, setup.a_true
    traj = setup.circle(duration=cfg.duration)
    view = setup.view  # the FoV cone and focus band (the rig's camera, or the paper's)
    q0 = initial_configuration(platform, a_true, traj.position[0], setup.q_guess, view.focus_distance)
    core = ControllerCore(platform, q0, a_true, mode=cfg.controller, split_update=False, neutral=cfg.neutral,
                          workspace=setup.workspace, prior=setup.prior, view=view)
    core.publish_metrics = False  # RunMetrics below measures what Table II needs
    ctrl = core.ctrl
    ctrl.K = controller_camera  # the measured line through the controller's camera model (the recording's overlay too)
    if cfg.controller == "adaptive":
        ctrl.shaft_distance = cfg.shaft_distance  # what the oracle's shaft pixel means (with second_keypoint)
        if cfg.adapt != "all":
            ctrl.set_adapted(adapted_mask(cfg.adapt))
        if cfg.adapt_intrinsics:
            ctrl.adapt_intrinsics()  # starting at controller_camera, default bounds
    if cfg.keep_series and cfg.controller == "adaptive":
        ctrl._a_true_for_series = a_true  # sim only: parameter error over time for the figure
    sim = SimPlatform(platform, a_true, q0, intrinsics=true_camera, vibration=cfg.vibration)
    weights = None if setup.rig is None else setup.rig.camera.tracker_weights
    tracker = make_tracker(cfg.tracker, cfg.seed, true_camera, cfg.backgrounds, weights,
                           cfg.shaft_distance if cfg.second_keypoint else None, cfg.render, view.focus_distance)
    pipeline = MeasurementPipeline(cfg.pipeline, tracker, seed=cfg.seed + 1000, intrinsics=true_camera)
    metrics = RunMetrics(view.theta_safe, (view.focus_distance, view.focus_band), intrinsics=true_camera,
                         keep_series=cfg.keep_series)  # real FoV: the true pinhole's
    coll_spec = collision_spec(platform)
    r2_probe, r2_margin = AutoNeutralView(platform, view.focus_distance), {}  # R2's normalised margins (true)
    dt = 1.0 / cfg.rate
    n_ticks = int(round(cfg.duration * cfg.rate))
    # the truth the metrics read depends on q alone: kept and evaluated in one pass after the run, unless a
    # recorder needs it each tick or the camera vibrates (its view then depends on t too)
    qs = None if recorder is not None or sim.vibration.active else np.empty((n_ticks, 16))
    obs_samples = []  # (q, â) of every observability_every-th update, the â it was built on
    wall0 = time.perf_counter()
    for k in range(n_ticks):
        t = k * dt
        q = sim.q.copy()
        meas = pipeline.poll(t, q, partial(sim.viewed_model, t))  # the camera's view: its vibration included
        p, v, _ = traj.sample(t)
        tip = None if meas is None else TipSample(meas.u, meas.v, meas.confidence, True, meas.shaft)
        updates, a_before = ctrl.updates, ctrl.a_hat
        c0 = time.perf_counter()
        out = core.step(t, q, p, v, tip, None if meas is None else meas.frame_t)
        cycle = time.perf_counter() - c0
        if cfg.observability_every and ctrl.updates != updates and updates % cfg.observability_every == 0:
            obs_samples.append((meas.q, a_before))
        status = "solved" if out.status == "ok" else "failed"
        if qs is not None:
            qs[k] = q
            metrics.add_controller(t, core.last_model, status, ctrl.task.last_minima(), cycle)
        else:
            true_model = sim.true_model()
            h_coll = true_model.collision_rows(coll_spec)[0]
            metrics.add(t, sim.viewed_model(t), core.last_model, status, ctrl.task.last_minima(), h_coll, cycle)
            for fam, x in r2_probe.normalised_margins(true_model, h_coll).items():
                r2_margin[fam] = min(x, r2_margin.get(fam, math.inf))
        if recorder is not None:
            _record_tick(recorder, k, t, cfg.rate, q, out.q_dot, k / n_ticks, true_model, core.last_model, tip,
                         None if meas is None else meas.frame_t, ctrl, a_true, ctrl.updates != updates, metrics)
        sim.step(out.q_dot, dt)
        if progress is not None and k % int(cfg.rate) == 0:
            progress(t)
    if qs is not None and n_ticks:  # the run's truth in one pass (the per-tick path's numbers, to the bit)
        _, dist, ang, u, v, h = true_views(qs, sim.a_true, *_chain_spec(platform), coll_spec, true_camera.fx,
                                           true_camera.fy)
        metrics.add_truths(u, v, ang, dist, h.min(axis=1) < 0)
        r2_margin = r2_probe.normalised_margins_over(qs, h)
    wall = time.perf_counter() - wall0
    out = {
        "controller": cfg.controller,
        "seed": cfg.seed,
        "mismatch": cfg.mismatch, "mismatch_scale": cfg.mismatch_scale,
        "tracker": cfg.tracker, "backgrounds": cfg.backgrounds,
        **({"render": cfg.render} if cfg.tracker == "unet" else {}),
        "neutral": cfg.neutral,
        "rig": None if setup.rig is None else setup.rig.name,
        "true_focal_error": cfg.true_focal_error,
        "true_k1": cfg.true_k1,
        "controller_intrinsics": cfg.controller_intrinsics,
        "adapt_intrinsics": cfg.adapt_intrinsics,
        **({"second_keypoint": True, "shaft_distance_mm": 1e3 * cfg.shaft_distance} if cfg.second_keypoint else {}),
        "vibration_m": cfg.vibration_m, "vibration_hz": cfg.vibration_hz,
        "duration_s": cfg.duration,
        "rate_hz": cfg.rate,
        **metrics.summary(),
        "r2_min_normalised_margin": r2_margin,  # AutoNeutralView.normalised_margins, min over the run
        "task_qp_retries": ctrl.task.retries, "task_qp_relaxed": ctrl.task.relaxed,  # TaskController.step
        # qp.ActiveSetQP: ticks with a row or bound active (solved exactly), ticks proxsuite solved
        "task_qp_constrained": ctrl.task.qp.constrained, "task_qp_proxsuite": ctrl.task.qp.solves - ctrl.task.qp.fast,
        "realtime_factor": cfg.duration / wall,
        "wall_s": wall,
        "pipeline": {**asdict(cfg.pipeline), "frames": pipeline.frames, "dropped": pipeline.dropped,
                     "not_visible": pipeline.not_visible, "false_detections": pipeline.false_detections,
                     **({"tracker_modes": dict(tracker.tracker.counts)}  # RoiTracker: window / whole-frame frames
                        if hasattr(getattr(tracker, "tracker", None), "counts") else {})},
    }
    if cfg.controller == "adaptive":
        out.update(ctrl.report(a_true, true_camera))
        out["adapt"] = cfg.adapt
        if cfg.observability_every and obs_samples:
            from controller.control.observability import run_observability

            sigma = ctrl.gains.damping / np.sqrt(ctrl.Lambda2)  # the prior half-widths (Λ_a = λ_a / σ)
            out["observability"] = {"every": cfg.observability_every, **run_observability(
                platform, obs_samples, adapted_mask(cfg.adapt), sigma, focal_px=ctrl.K.fx)}
    if recorder is not None:
        summary = {k: v for k, v in out.items() if k not in ("pipeline", "parameter_error")}
        out["run_id"] = recorder.run_id
        recorder.finish(summary)
    if cfg.keep_series:
        out["series"] = metrics.series
        if cfg.controller == "adaptive":
            out["series"].update(ctrl.series)
    return out
