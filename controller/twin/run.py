r"""The twin process: a rig's robots and camera on the bus, as the real robot stack would put them there.

Everything goes over Zenoh as bytes, on the keys of the rig's ``[driver]`` and ``[camera.source]``
(zenoh-bridge-ros2dds conventions): per branch a ``sensor_msgs/msg/JointState`` at ``rate_hz`` (250 Hz)
out and ``std_msgs/msg/Float64MultiArray`` velocities in (:mod:`.robot`); ``sensor_msgs/msg/CompressedImage``
frames at ``camera_hz`` (32 Hz) out (:mod:`.render`), stamped with the ROS time of the poses they show,
the clock of the joint states (``time.time()``). The joint-state thread runs at SCHED_FIFO
``rt_priority`` where permitted (a robot's controller has its own CPU; here it shares the controller's). The true parameters are drawn from the rig's prior
(``seed``, ``mismatch``), as :class:`~controller.sim.world.SimWorld` draws them, and the robots start
where it starts them (the tip on the experiment circle's first point).

Sessions: the robot side joins with the ``robot`` role (its keys are the robot's rights,
:mod:`controller.bus.rights`); the truth (:mod:`.truth`, ``truth_hz``) goes out on
``fovcam/<system>/twin/truth`` with the ``twin`` role, or, with ``truth_listen``, on a plain peer
session listening there for observers (the controller's peer session does not forward between peers).
"""

from __future__ import annotations

import json
import logging
import threading
import time
from dataclasses import dataclass

import zenoh

from controller.bus.keys import Keys
from controller.bus.session import auth_config, open_session
from controller.hardware.cdr import CompressedImageMsg
from controller.kinematics.model import evaluate_model
from controller.rig import Rig, RigFileError, intrinsics_from_rig
from controller.sim.world import SimWorld
from controller.twin.render import TwinCamera
from controller.twin.robot import TwinRobot
from controller.twin.truth import truth

log = logging.getLogger(__name__)

__all__ = ["Twin", "TwinOptions", "check_twin_rig"]


@dataclass(frozen=True)
class TwinOptions:
    """``fovcam twin``'s settings (rates [Hz], times [s])."""

    system: str = "sim"
    seed: int = 0
    mismatch: str = "typical"
    endpoint: str | None = None
    zenoh_config: str | None = None
    rate_hz: float = 250.0
    camera_hz: float = 32.0
    truth_hz: float = 50.0
    render_scale: float = 0.5
    truth_listen: str | None = None
    command_timeout_s: float = 0.1
    rt_priority: int = 40  # SCHED_FIFO of the joint-state thread, below the controller loop's 50 (0: normal)


def check_twin_rig(rig: Rig) -> None:
    """The twin plays ROS 2 robots and a CompressedImage camera: RigFileError (one line) otherwise."""
    if rig.driver is None or rig.driver.kind != "ros2":
        raise RigFileError(f"{rig.path}: driver.kind: = {rig.driver_kind!r}: fovcam twin plays ROS 2 robots "
                           "(kind = \"ros2\")")
    src = rig.camera.source
    if src.kind != "ros2" or not src.compressed:
        raise RigFileError(f"{rig.path}: camera.source: fovcam twin plays a ROS 2 camera sending "
                           "sensor_msgs/msg/CompressedImage (kind = \"ros2\", the default message_type)")


RETRY = {"period_init_ms": 100, "period_max_ms": 250, "period_increase_factor": 1.5}  # reconnect quickly


def _bus_session(opts: TwinOptions, role: str) -> zenoh.Session:
    """A session of ``role`` to the controller (or router) that retries every ≤ 0.25 s: the twin starts
    first, and the controller's start-up check wants its joint states within 2 s of listening."""
    cfg = auth_config(role, system=opts.system, listen=False, endpoint=opts.endpoint, config_file=opts.zenoh_config)
    cfg.insert_json5("connect/retry", json.dumps(RETRY))
    return zenoh.open(cfg)


def _publisher(session: zenoh.Session, key: str, realtime: bool):
    return session.declare_publisher(key, encoding=zenoh.Encoding.APPLICATION_CDR,
                                     congestion_control=zenoh.CongestionControl.DROP,
                                     priority=zenoh.Priority.REAL_TIME if realtime else zenoh.Priority.DATA,
                                     express=realtime)


class Twin:
    """The twin of ``rig`` (a checked :class:`~controller.rig.Rig`) with ``opts``; :meth:`run` plays it."""

    def __init__(self, rig: Rig, opts: TwinOptions) -> None:
        check_twin_rig(rig)
        self.rig, self.opts = rig, opts
        w = SimWorld(opts.seed, opts.mismatch, rig=rig)
        self.platform, self.a_true = w.platform, w.a_true
        spec = rig.driver
        self.robot = TwinRobot(w.platform, w.a_true, w.q0, [b.joints for b in spec.branches], opts.command_timeout_s)
        self.K = intrinsics_from_rig(rig)
        self.focus = (rig.camera.view.focus_distance, rig.camera.view.focus_band)
        self.frame_id = f"{rig.name}_camera_optical_frame"
        self.session = _bus_session(opts, "robot")
        self.truth_session = (open_session(listen=True, endpoint=opts.truth_listen) if opts.truth_listen
                              else _bus_session(opts, "twin"))
        self._states = [_publisher(self.session, b.state_key, True) for b in spec.branches]
        self._image = _publisher(self.session, rig.camera.source.key, False)
        self._truth = self.truth_session.declare_publisher(Keys(opts.system).twin_truth,
                                                           encoding=zenoh.Encoding.APPLICATION_JSON,
                                                           congestion_control=zenoh.CongestionControl.DROP)
        self._subs = [self.session.declare_subscriber(b.command_key, self._on_command(i))
                      for i, b in enumerate(spec.branches)]
        self.camera = TwinCamera(self.K, self._publish_frame, opts.render_scale, opts.seed,
                                 focus_m=rig.camera.view.focus_distance)
        self.ticks = 0
        self.images = 0

    def _on_command(self, branch: int):
        def cb(sample: zenoh.Sample) -> None:
            self.robot.on_command(branch, sample.payload.to_bytes(), time.monotonic())
        return cb

    def _publish_frame(self, stamp: float, jpeg: bytes) -> None:
        if jpeg:
            self._image.put(CompressedImageMsg(stamp, self.frame_id, "jpeg", jpeg).encode())
            self.images += 1

    def wait_ready(self, timeout_s: float = 120.0) -> bool:
        """True once the renderer is up (textures made); False if it died or took longer than ``timeout_s``."""
        from controller.tracker.process import wait_child_ready

        return wait_child_ready(self.camera.ready, self.camera.alive, timeout_s)

    def run(self, duration_s: float | None = None, stop: threading.Event | None = None) -> dict:
        """Play until ``stop`` is set or ``duration_s`` [s] passed; returns counts."""
        import gc

        from controller.runtime.realtime import enter_realtime, leave_realtime

        gc.collect()
        gc.freeze()  # what exists now never gets scanned again: no collection pauses the joint states for tens of ms
        stop = stop or threading.Event()
        o = self.opts
        realtime = enter_realtime(o.rt_priority)  # the robots' own controllers run on their own hardware
        period, cam_period, truth_period = 1.0 / o.rate_hz, 1.0 / o.camera_hz, 1.0 / o.truth_hz
        t0 = next_tick = next_cam = next_truth = time.monotonic()
        while not stop.is_set() and (duration_s is None or next_tick - t0 < duration_s):
            now = time.monotonic()
            self.robot.step(now)
            stamp = time.time()
            for pub, payload in zip(self._states, self.robot.joint_states(stamp), strict=True):
                pub.put(payload)
            self.ticks += 1
            if now >= next_cam or now >= next_truth:
                m = evaluate_model(self.platform, self.robot.q(), self.a_true)
                if now >= next_cam:
                    self.camera.submit(stamp, m.pose(1), m.pose(0))
                    next_cam = max(next_cam + cam_period, now - cam_period)
                if now >= next_truth:
                    self._truth.put(json.dumps(truth(stamp, m, self.K, self.focus)))
                    next_truth = max(next_truth + truth_period, now - truth_period)
            next_tick = max(next_tick + period, now - period)  # no catch-up bursts after a stall
            stop.wait(max(0.0, next_tick - time.monotonic()))
        if realtime:
            leave_realtime()
        return {"ticks": self.ticks, "images": self.images, "dropped_frames": self.camera.dropped,
                "commands": self.robot.commands, "bad_commands": self.robot.bad_commands}

    def close(self) -> None:
        self.camera.close()
        for h in [*self._subs, *self._states, self._image, self._truth]:
            try:
                h.undeclare()
            except zenoh.ZError:
                pass
        for s in {id(self.session): self.session, id(self.truth_session): self.truth_session}.values():
            s.close()
