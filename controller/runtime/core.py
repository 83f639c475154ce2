"""The controller core: one tick of the paper's method, used unchanged by the live loop and by
``fovcam experiment``.

:class:`ControllerCore` runs the task QP every tick and the adaptation update on each new gated
measurement (mode ``"adaptive"``). Live, an update is split over three ticks (``split_update``);
the headless experiment runs it whole. The loop relies only on
:class:`~controller.runtime.core_protocol.ControlCore`.
"""

from __future__ import annotations

import collections
import math

import numpy as np

from controller.bus.messages import FRAMES_HZ
from controller.control.adaptation_gains import parameter_error_by_kind
from controller.control.adaptive import AdaptiveController
from controller.control.approach import limit_rotation_error, limit_tip_error
from controller.control.constraints import collision_spec, default_constraints
from controller.control.drill_teleop import (
    MAX_DRILL_TILT_DEG,
    clamp_tilt,
    integrate_rotation,
    tilt_deg,
)
from controller.control.measurement import Measurement
from controller.control.scenario import Scenario
from controller.control.trajectory import Trajectory, TrajectoryLimits, Workspace
from controller.kinematics import camera, dq
from controller.kinematics.axes import drill_axis
from controller.kinematics.model import evaluate_model
from controller.kinematics.platform import Platform
from controller.runtime.core_protocol import CoreOutput


def model_frames(*models) -> np.ndarray:
    """(20 k, 8) poses for the console, 20 per model: per branch its base, frames 1..8 and effector
    (vec8). All models in one batched conversion (this runs at ≤ 30 Hz inside a 250 Hz tick)."""
    kins = [k for m in models for k in m.kin]
    R = np.concatenate([np.concatenate([k.frames_R, k.R_x[None]]) for k in kins])
    p = np.concatenate([np.concatenate([k.frames_p, k.t[None]]) for k in kins])
    return dq.from_rt(dq.from_rotation_matrix(R), p)


class ControllerCore:
    """Task QP every tick, adaptation on each gated measurement (mode "adaptive").

    Live, an adaptation update is spread over three ticks (:meth:`AdaptiveController.prepare` in the tick
    after the frame's result arrives, ``update_rows`` at the next tick's q, ``solve_update`` in the one
    after), so that no 4 ms tick carries more than a third of it, nor the tick that receives the frame's
    result any of it; the headless experiment runs the whole update in the tick the result arrives.
    """

    n = 16

    def __init__(self, platform: Platform, q0: np.ndarray, a_true: np.ndarray | None = None, mode: str = "adaptive",
                 workspace: Workspace | None = None, limits: TrajectoryLimits | None = None,
                 split_update: bool = True, a_hat0: np.ndarray | None = None, neutral: str = "centre",
                 prior: tuple | None = None, view: camera.ViewLimits | None = None):
        """``platform`` the nominal model, ``q0`` (16,) the joint positions at start, ``a_true`` (88,)
        the true parameters (simulation only: true-model metrics; None on hardware), ``a_hat0`` the
        initial estimate (default nominal), ``neutral`` R2's neutral view (see
        :class:`~controller.control.scenario.Scenario`). ``split_update``: spread an adaptation
        update over three ticks (live) or run it whole in the tick its measurement arrives (headless).
        ``prior``: the adaptation's ``(a_min, a_max, σ)`` (88,) each [m, rad] (a rig file's, see
        :class:`~controller.control.adaptive.AdaptiveController`); None: the "typical" profile's. ``view``: the
        FoV cone and focus band the task keeps and R2's neutral view's distance
        (:class:`~controller.kinematics.camera.ViewLimits`, a rig file's; None: the paper's)."""
        P = platform
        self.platform, self.q0 = P, np.asarray(q0, dtype=np.float64)
        self.a_true = None if a_true is None else np.asarray(a_true, dtype=np.float64)
        limits = limits or TrajectoryLimits()
        self.workspace, self.max_tip_speed, self.max_angular_speed = workspace or Workspace(), limits.max_speed, \
            limits.max_angular_speed
        self.split_update = split_update
        self.view = view or camera.DEFAULT_VIEW
        self.q_dot_max, self.q_min, self.q_max = P.q_dot_max, P.q_min, P.q_max
        a_hat0 = P.a_nominal if a_hat0 is None else np.asarray(a_hat0, dtype=np.float64)
        est0 = evaluate_model(P, self.q0, a_hat0)
        hold = Trajectory(np.array([0.0, 1.0]), np.stack([est0.translation(0)] * 2))
        self.scenario = Scenario(hold, est0.pose(0)[:4].copy(), est0.translation(1).copy(), neutral,
                                 focus_distance=self.view.focus_distance)
        self.prior = prior
        self.ctrl = AdaptiveController(P, a_hat0, self.scenario, default_constraints(P, self.view), prior=prior)
        self._queued: Measurement | None = None  # newest new measurement, not yet prepared
        self._prepared = None  # a PreparedUpdate whose rows are evaluated in the next tick
        self._rows = None  # (PreparedUpdate, UpdateRows) to solve in the next tick
        self.mode = "kinematic"
        self.set_mode(mode)
        self.true_metrics = self.a_true is not None
        self.publish_metrics = True  # the loop's per-tick metrics (the headless experiment keeps its own)
        self.last_model = None  # the estimated model of the last step
        self._collision_spec = collision_spec(P)
        self._q_hist: collections.deque = collections.deque(maxlen=256)
        self._next_frames_t = -math.inf  # controller time [s] at which the frame poses are due again
        self._hold: np.ndarray | None = None
        self._hold_r: np.ndarray | None = None  # the drill rotation to hold (None: the start rotation)
        self.drill_axis0 = drill_axis(self.scenario.r1_hold)  # the start axis the teleop tilt limit is about
        self.max_drill_tilt_deg = MAX_DRILL_TILT_DEG
        self._turning = False  # a rotation teleop velocity came with the last tick
        self._last_t = None

    def warm_up(self) -> None:
        """Run every compute path once on a throwaway controller (numba kernels loaded, both QPs
        built, telemetry conversions) so the loop's first timed ticks cost what later ones do.
        Nothing of this core's state changes."""
        P, q = self.platform, self.q0
        ctrl = AdaptiveController(P, P.a_nominal, self.scenario, default_constraints(P, self.view), prior=self.prior)
        model = evaluate_model(P, q, P.a_nominal)
        ctrl.task.step(model, self.scenario.target(0.0, model))
        uv = camera.project_camera(camera.camera_point(model.rotation_matrix(1), model.translation(1),
                                                       model.translation(0)))
        if uv is not None:
            ctrl.adapt(0.0, q, Measurement(uv[0] + 1.0, uv[1], 1.0, 0.0, q))
        if self.true_metrics:
            tm = evaluate_model(P, q, self.a_true)
            tm.collision_rows(self._collision_spec)
            model_frames(model, tm)
            parameter_error_by_kind(P.a_nominal, self.a_true)
        else:
            model_frames(model)

    @property
    def intrinsics(self):
        """The camera's :class:`~controller.kinematics.camera.Intrinsics` the controller measures through
        (the rig's in the hardware mode); the loop's supervisor checks tracked pixels against its image."""
        return self.ctrl.K

    def set_mode(self, mode: str) -> None:
        if mode not in ("kinematic", "adaptive"):
            raise ValueError(f"mode must be kinematic|adaptive, got {mode!r}")
        self.mode = mode
        self._queued = self._prepared = self._rows = None  # an update in flight belongs to the old mode

    def reset_estimate(self) -> None:
        self.ctrl.reset_estimate()
        self.reanchor()

    def reanchor(self) -> None:
        """Hold the tip where the (current) estimated model puts it: nothing moves until a target does."""
        self._hold = None

    def _q_at(self, frame_t: float) -> np.ndarray:
        best = min(self._q_hist, key=lambda tq: abs(tq[0] - frame_t))
        return best[1]

    def step(self, t, q, tip_target, tip_velocity, measurement, frame_t, tip_rotation=None,
             tip_angular=None) -> CoreOutput:
        q = np.asarray(q, dtype=np.float64)
        self._q_hist.append((t, q.copy()))
        dt = 0.0 if self._last_t is None else max(0.0, t - self._last_t)
        self._last_t = t
        ctrl = self.ctrl
        updated = arrived = False
        if (self.mode == "adaptive" and measurement is not None and frame_t is not None and measurement.visible
                and ctrl.take_frame(frame_t)):  # before the q lookup: only new frames need it
            self._queued = Measurement(measurement.u, measurement.v, measurement.confidence, frame_t,
                                       self._q_at(frame_t), getattr(measurement, "shaft", None))
            arrived = True
        v = np.zeros(3) if tip_velocity is None else np.asarray(tip_velocity, dtype=np.float64)
        if tip_target is not None:  # tip_velocity is then the target's velocity (feed-forward)
            self._hold = self.workspace.clamp(tip_target)
        if tip_rotation is not None:
            self._hold_r = np.asarray(tip_rotation, dtype=np.float64)
        hold, hold_r = self._hold, self._hold_r

        def current_target(m):  # the task's targets for the Lyapunov row of the adaptation
            return self.scenario.task_target(m, m.translation(0) if hold is None else hold, v, hold_r)

        # live, one stage of an adaptation update per tick (a third each, not the whole in one tick): solve the
        # one with rows, else the rows of the prepared one at this q, else prepare the newest measurement
        # queued in an earlier tick (the tick a frame's result arrives also records and publishes it);
        # the task QP below uses â as it is
        if not self.split_update and self._queued is not None:  # headless: the whole update now
            updated = ctrl.adapt(t, q, self._queued, current_target)
            self._queued = None
        elif self._rows is not None:
            updated = ctrl.solve_update(t, *self._rows)
            self._rows = None
        elif self._prepared is not None:
            rows = ctrl.update_rows(t, q, self._prepared, current_target)
            self._rows = None if rows is None else (self._prepared, rows)
            self._prepared = None
        elif self._queued is not None and not arrived:
            self._prepared = ctrl.prepare(t, self._queued)
            self._queued = None
        model = evaluate_model(self.platform, q, ctrl.a_hat)
        self.last_model = model
        self.scenario.advance(t, model)  # "auto": R2's viewing direction, once a tick
        t_hat = model.translation(0)
        eta, v_max = ctrl.task.gains.eta_q, self.max_tip_speed
        if self._hold is None:
            self._hold = t_hat.copy()
        if tip_target is None:  # teleop integrates its velocity into the target, which never runs
            # more than the cap's worth of error ahead of the tip, nor out of the workspace
            ahead = self._hold + v * dt - t_hat
            n = float(np.linalg.norm(ahead))
            self._hold = self.workspace.clamp(t_hat + (ahead * (v_max / eta / n) if n > v_max / eta else ahead))
        # the last guard: whatever moved the target or the model, the tip is never asked to go faster
        t1, v, _ = limit_tip_error(t_hat, self._hold, v, eta, v_max)
        tilt_limited, turning = False, tip_rotation is None and tip_angular is not None and np.any(tip_angular)
        if turning:
            hold_r, tilt_limited = self._turn_hold(model.pose(0)[:4], np.asarray(tip_angular, dtype=np.float64), dt)
        elif self._turning and tip_rotation is None:  # released: hold the drill where it is (no angular
            hold_r = self._hold_r = model.pose(0)[:4].copy()  # feed-forward, so the hold led it by ω/η)
        self._turning = turning
        r1 = None if hold_r is None else limit_rotation_error(model.pose(0)[:4], hold_r, eta, self.max_angular_speed)
        res = ctrl.task.step(model, self.scenario.task_target(model, t1, v, r1))
        metrics = self._metrics(t, model, q, updated) if self.publish_metrics else {}
        metrics["drill_tilt_limited"] = tilt_limited
        metrics["task_qp_relaxed"] = res.relaxed  # violated rows held this tick (TaskController.step)
        if res.status == "solved":
            return CoreOutput(res.q_dot, "ok", metrics)
        return CoreOutput(res.q_dot, "qp_failed", metrics,
                          f"task QP {ctrl.task.qp.last_status} after {res.iterations} iterations")

    def _turn_hold(self, r_hat: np.ndarray, omega: np.ndarray, dt: float) -> tuple[np.ndarray, bool]:
        """Rotation teleop: the held drill rotation turned by ``omega`` (3,) [rad/s, world] for ``dt``
        [s] (its magnitude capped at the angular speed cap), its axis kept within
        ``max_drill_tilt_deg`` of the start axis, and never more than the cap's worth of error ahead
        of the drill ``r_hat`` (so a release stops it at once). Returns ``(hold, tilt clamped)``."""
        n, cap = float(np.linalg.norm(omega)), self.max_angular_speed
        if n > cap:
            omega = omega * (cap / n)
        r_prev = self.scenario.r1_hold if self._hold_r is None else self._hold_r
        r_new, clamped = clamp_tilt(integrate_rotation(r_prev, omega, dt), r_prev, self.drill_axis0,
                                    self.max_drill_tilt_deg)
        self._hold_r = limit_rotation_error(r_hat, r_new, self.ctrl.task.gains.eta_q, cap)
        return self._hold_r, clamped

    def _metrics(self, t, est, q, updated) -> dict:
        """This tick's metrics; the frame poses (``frames_est``, ``frames_true``) only in the ticks that
        refresh them, at most ``FRAMES_HZ`` times per second of controller time."""
        ctrl = self.ctrl
        period = 1.0 / FRAMES_HZ
        refresh = t >= self._next_frames_t or t < self._next_frames_t - period  # due, or the clock went back
        if refresh:  # the next one a period later (30 Hz on average), or a period from now when off the grid
            nxt = self._next_frames_t + period
            self._next_frames_t = nxt if t < nxt <= t + period else t + period
        p_c = camera.camera_point(est.rotation_matrix(1), est.translation(1), est.translation(0))
        out = {
            "tip_pixel_est": camera.project_camera(p_c, ctrl.K),
            "angle_to_axis_deg": math.degrees(camera.angle_of(p_c)),
            "drill_tilt_deg": tilt_deg(est.drill_axis(), self.drill_axis0),
            "focus_distance_m": math.sqrt(float(p_c @ p_c)),
            "tip_position_est": est.translation(0).copy(),
            "tip_pose_est": est.pose(0).copy(),
            "camera_pose": est.pose(1).copy(),
            "a_hat": ctrl.a_hat.copy(),
            "adaptation_updated": bool(updated),
            "measurement_error_deg": None if ctrl.last_error_rad is None else math.degrees(ctrl.last_error_rad),
        }
        if self.true_metrics:
            tm = evaluate_model(self.platform, q, self.a_true)
            p_t = camera.camera_point(tm.rotation_matrix(1), tm.translation(1), tm.translation(0))
            if refresh:
                both = model_frames(est, tm)
                out["frames_est"], out["frames_true"] = both[:20], both[20:]
            out.update({
                "camera_pose_true": tm.pose(1).copy(),
                "tip_pixel_true": camera.project_camera(p_t),
                "angle_to_axis_true_deg": math.degrees(camera.angle_of(p_t)),
                "in_fov": camera.in_real_fov(camera.project_camera(p_t)),
                "tip_position_true": tm.translation(0).copy(),
                "tip_pose_true": tm.pose(0).copy(),
                "param_error": parameter_error_by_kind(ctrl.a_hat, self.a_true) if updated else None,
                "collision": bool(tm.collision_rows(self._collision_spec)[0].min() < 0),
            })
        elif refresh:
            out["frames_est"] = model_frames(est)
        return out


