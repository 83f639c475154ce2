"""Per-tick telemetry of the loop: the ``state`` message, bus publishing and the run recording.

Rates at the default 250 Hz: ``state`` every tick, ``frames`` when the core refreshed them (≤ 30 Hz),
``params`` and ``/loop`` at 10 Hz, poses every ``pose_every`` ticks, ``tip`` and ``camera/jpeg`` when
new. Non-finite numbers from the core never reach the wire: they become None (``null``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from controller.bus.fields import finite_matrix, finite_number, finite_vector
from controller.bus.messages import N_FRAMES, Frames, Params, State, Tip, camera_attachment
from controller.runtime.run_writer import write_tick

_vec, _num = finite_vector, finite_number


@dataclass
class TelemetryBook:
    """What telemetry carries from one tick to the next (``ControlLoop.telemetry``)."""

    fov_in: int = 0  # ticks with the tip in the FoV
    fov_known: int = 0  # ticks with a known in_fov
    slot_10hz: int | None = None  # int(t * 10) of the last 10 Hz publication
    lateness_p99_s: float = 0.0  # p99 tick lateness of the last second, refreshed at 10 Hz [s]
    last_tip_t: float | None = None  # frame time of the last published tip [s]
    last_frame_seq: int | None = None  # seq of the last published camera frame

    def fov_ratio(self) -> float | None:
        return self.fov_in / self.fov_known if self.fov_known else None


def publish_tick(loop, t, js, q_dot, target, progress, m: dict, result, frame_t, status: str) -> State:
    """Build this tick's :class:`State`; publish state/frames/params/tip/camera and record the run channels.

    ``loop`` is the :class:`~controller.runtime.loop.ControlLoop`: its ``publishers``, ``recorder``,
    counters and ``telemetry`` book. ``status``: the motion status the tick ran with, read with its target
    (a command thread may have changed the loop's since: a ``start`` applied mid-tick would otherwise
    publish "running" beside this tick's empty target).
    """
    sup, rec, pubs, book = loop.supervisor, loop.recorder, loop.publishers, loop.telemetry
    metrics = State.from_metrics(m)
    in_fov = metrics["in_fov"]
    if in_fov is not None:
        book.fov_in += in_fov
        book.fov_known += 1
    every_10hz = int(t * 10.0) != book.slot_10hz
    if every_10hz:  # the p99 of the last second, refreshed at 10 Hz
        lat = sorted(loop.lateness)
        book.lateness_p99_s = lat[int(0.99 * (len(lat) - 1))] if lat else 0.0
    state = State(
        t=t, q=js.q.tolist(), q_dot=q_dot.tolist(), mode=loop.mode,
        motion="teleop" if sup.teleop_active and status != "running" else status,
        estop=sup.estop, progress=float(progress), tip_target=_vec(target, 3),
        fov_ratio_so_far=book.fov_ratio(), period_s=loop.period_s, lateness_p99_s=book.lateness_p99_s,
        overruns=loop.overruns, qp_failures=sup.qp_failures, adaptation_paused=sup.adaptation_paused_total,
        tick=loop.tick, commands_rejected=loop.commands_rejected, **metrics)
    loop.last_state = state
    if pubs:  # attachment: publish time, int64 little-endian Unix ns (latency monitoring)
        # every optional field went through finite_* and q_dot through the supervisor; only q
        # (the driver's) is checked here, and a non-finite one takes the full check (which refuses it)
        finite_q = math.isfinite(sum(state.q))
        pubs["state"].put(state.to_json(check=False) if finite_q else state,
                          attachment=time.time_ns().to_bytes(8, "little", signed=True))
    est = finite_matrix(m.get("frames_est"), N_FRAMES, 8)  # the core hands frames only when it refreshed them
    if est is not None:
        loop.last_frames = Frames(t, est, finite_matrix(m.get("frames_true"), N_FRAMES, 8))
        if pubs:
            pubs["frames"].put(loop.last_frames.to_json(check=False))
    # 10 Hz by the clock (not by tick count), so the rate holds when ticks overrun
    book.slot_10hz = int(t * 10.0)
    a_hat = _vec(m.get("a_hat"), 88)
    params = Params(t, a_hat, m.get("param_error")) if a_hat is not None and every_10hz else None
    if params is not None and pubs:
        pubs["params"].put(params)
    if every_10hz and book.slot_10hz % 10 == 0 and loop.setup is not None and "setup" in pubs:
        pubs["setup"].put(loop.setup)  # once a second: who joins late learns what runs
    tip = None
    if result is not None and frame_t is not None and frame_t != book.last_tip_t:
        book.last_tip_t = frame_t
        tip = Tip(_num(getattr(result, "u", None)), _num(getattr(result, "v", None)),
                  float(np.clip(getattr(result, "confidence", 0.0), 0, 1)), bool(getattr(result, "visible", False)),
                  float(frame_t))
        if pubs:
            pubs["tip"].put(tip)
    frame = loop.camera.latest() if loop.camera is not None else None
    if frame is not None and frame.seq != book.last_frame_seq:
        book.last_frame_seq = frame.seq
        if pubs:
            pubs["camera"].put(frame.jpeg, attachment=camera_attachment(frame.seq, frame.t_sim, frame.t_wall,
                                                                        frame.width, frame.height))
        if rec is not None:
            rec.image(t, frame.jpeg, frame.width, frame.height)
    if rec is not None:
        write_tick(rec, loop.tick, t, js.q, q_dot, {
            **{k: m.get(k) for k in ("angle_to_axis_deg", "angle_to_axis_true_deg", "in_fov", "focus_distance_m",
                                     "collision", "measurement_error_deg")},
            "qp_failures": sup.qp_failures, "overruns": loop.overruns, "progress": float(progress),
            "motion": state.motion}, tip_pose_est=m.get("tip_pose_est"), tip_pose_true=m.get("tip_pose_true"),
            camera_pose=m.get("camera_pose"), tip=tip, frame_t=frame_t, tip_pixel_est=m.get("tip_pixel_est"),
            frames_est=m.get("frames_est"), frames_true=m.get("frames_true"),
            a_hat=a_hat if m.get("adaptation_updated") else None, error=m.get("param_error"),
            loop={"period_s": loop.period_s, "lateness_p99_s": state.lateness_p99_s, "overruns": loop.overruns,
                  "qp_failures": sup.qp_failures, "adaptation_paused": sup.adaptation_paused} if every_10hz else None)
    return state
