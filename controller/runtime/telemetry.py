"""Per-tick telemetry of the loop: the ``state`` message, bus publishing and the run recording.

Rates at the default 250 Hz: ``state`` every tick, ``params`` and ``/loop`` at 10 Hz, poses every
``pose_every`` ticks, ``tip`` and ``camera/jpeg`` when new. Non-finite numbers from the core
never reach the wire: they become None (``null``).
"""

from __future__ import annotations

import math
import time

import numpy as np

from controller.bus.messages import Params, State, Tip, camera_attachment
from controller.runtime.run_writer import write_tick


def _vec(x, n):
    """(n,) vector as a list of floats, or None when absent, of another size, or not finite."""
    if x is None:
        return None
    v = x.tolist() if isinstance(x, np.ndarray) and x.ndim == 1 else np.asarray(x, float).reshape(-1).tolist()
    return v if len(v) == n and math.isfinite(sum(v)) else None


def _num(x):
    return float(x) if x is not None and math.isfinite(x) else None


def _mat(a) -> list | None:
    """(20, 8) frame poses as nested lists, or None when absent or not finite."""
    if a is None:
        return None
    a = np.asarray(a, dtype=float)
    return a.tolist() if a.shape == (20, 8) and math.isfinite(a.sum()) else None


def publish_tick(loop, t, js, q_dot, target, progress, m: dict, result, frame_t) -> State:
    """Build this tick's :class:`State`; publish state/params/tip/camera and record the run channels.

    ``loop`` is the :class:`~controller.runtime.loop.ControlLoop` (its bus publishers, recorder, counters).
    """
    sup, rec, pubs = loop.supervisor, loop.recorder, loop._pubs
    in_fov = m.get("in_fov")
    if in_fov is not None:
        loop._fov[0] += bool(in_fov)
        loop._fov[1] += 1
    teleop_live = sup._teleop_v is not None
    every_10hz = int(t * 10.0) != getattr(loop, "_last_10hz_slot", None)
    if every_10hz or not hasattr(loop, "_lateness_p99"):  # the p99 of the last second, refreshed at 10 Hz
        lat = sorted(loop.lateness)
        loop._lateness_p99 = lat[int(0.99 * (len(lat) - 1))] if lat else 0.0
    state = State(
        t=t, q=js.q.tolist(), q_dot=q_dot.tolist(), mode=loop.mode,
        motion="teleop" if teleop_live and loop.motion.status != "running" else loop.motion.status,
        estop=sup.estop, progress=float(progress), tip_position_est=_vec(m.get("tip_position_est"), 3),
        tip_position_true=_vec(m.get("tip_position_true"), 3), tip_target=_vec(target, 3),
        camera_pose=_vec(m.get("camera_pose"), 8), angle_to_axis_deg=_num(m.get("angle_to_axis_deg")),
        focus_distance_m=_num(m.get("focus_distance_m")), in_fov=None if in_fov is None else bool(in_fov),
        fov_ratio_so_far=loop._fov[0] / loop._fov[1] if loop._fov[1] else None, period_s=loop.period_s,
        lateness_p99_s=loop._lateness_p99, overruns=loop.overruns,
        qp_failures=sup.qp_failures, adaptation_paused=sup.adaptation_paused_total, tick=loop.tick,
        commands_rejected=loop.commands_rejected,
        frames_true=_mat(m.get("frames_true")), frames_est=_mat(m.get("frames_est")),
        camera_pose_true=_vec(m.get("camera_pose_true"), 8),
        angle_to_axis_true_deg=_num(m.get("angle_to_axis_true_deg")),
        measurement_error_deg=_num(m.get("measurement_error_deg")),
        tip_pixel_est=_vec(m.get("tip_pixel_est"), 2), tip_pixel_true=_vec(m.get("tip_pixel_true"), 2))
    loop.last_state = state
    if pubs:  # attachment: publish time, int64 little-endian Unix ns (latency monitoring)
        # every optional field went through _vec/_num/_mat and q_dot through the supervisor; only q
        # (the driver's) is checked here, and a non-finite one takes the full check (which refuses it)
        finite_q = math.isfinite(sum(state.q))
        pubs["state"].put(state.to_json(check=False) if finite_q else state,
                          attachment=time.time_ns().to_bytes(8, "little", signed=True))
    # 10 Hz by the clock (not by tick count), so the rate holds when ticks overrun
    loop._last_10hz_slot = int(t * 10.0)
    a_hat = _vec(m.get("a_hat"), 88)
    params = Params(t, a_hat, m.get("param_error")) if a_hat is not None and every_10hz else None
    if params is not None and pubs:
        pubs["params"].put(params)
    tip = None
    if result is not None and frame_t is not None and frame_t != loop._last_tip_t:
        loop._last_tip_t = frame_t
        tip = Tip(_num(getattr(result, "u", None)), _num(getattr(result, "v", None)),
                  float(np.clip(getattr(result, "confidence", 0.0), 0, 1)), bool(getattr(result, "visible", False)),
                  float(frame_t))
        if pubs:
            pubs["tip"].put(tip)
    frame = loop.camera.latest() if loop.camera is not None else None
    if frame is not None and frame.seq != loop._last_frame_seq:
        loop._last_frame_seq = frame.seq
        if pubs:
            pubs["camera"].put(frame.jpeg, attachment=camera_attachment(frame.seq, frame.t_sim, frame.t_wall,
                                                                        frame.width, frame.height))
        if rec is not None:
            rec.image(t, frame.jpeg)
    if rec is not None:
        write_tick(rec, loop.tick, t, js.q, q_dot, {
            **{k: m.get(k) for k in ("angle_to_axis_deg", "angle_to_axis_true_deg", "in_fov", "focus_distance_m",
                                     "collision", "measurement_error_deg")},
            "qp_failures": sup.qp_failures, "overruns": loop.overruns, "progress": float(progress),
            "motion": state.motion}, tip_pose_est=m.get("tip_pose_est"), tip_pose_true=m.get("tip_pose_true"),
            camera_pose=m.get("camera_pose"), tip=tip, frame_t=frame_t,
            a_hat=a_hat if m.get("adaptation_updated") else None, error=m.get("param_error"),
            loop={"period_s": loop.period_s, "lateness_p99_s": state.lateness_p99_s, "overruns": loop.overruns,
                  "qp_failures": sup.qp_failures, "adaptation_paused": sup.adaptation_paused} if every_10hz else None)
    return state
