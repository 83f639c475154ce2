"""The fixed-rate control loop: read → gate measurement → core → supervisor → command → publish/record.

:meth:`ControlLoop.step` is one tick and is what tests call; :meth:`ControlLoop.run` adds timing:
a fixed period (default 250 Hz = 4 ms), waiting by ``sleep`` until ``spin_s`` before the deadline
(0.2 ms when the loop thread got real-time priority) and then spinning. A tick that ends after the next deadline is an *overrun*: the missed deadlines
are counted (``overruns``), published in ``state`` and skipped, never silently absorbed.

Commands arrive on the ``cmd/**`` queryable (Zenoh callback thread): they are validated there
completely (:func:`~controller.runtime.commands.parse_command` + :meth:`Motion.check`), answered, and only
then queued; the loop applies the inbox at the top of the next tick. ``estop`` additionally latches
the supervisor immediately in the callback thread (latching zero velocity is always safe).
"""

from __future__ import annotations

import collections
import gc
import logging
import queue
import threading
import time
import traceback

import numpy as np

from controller.bus.fields import ValidationError
from controller.bus.keys import Keys
from controller.bus.messages import Event, Frames, Reply, Setup, State
from controller.control.drill_teleop import MAX_DRILL_TILT_DEG
from controller.control.trajectory import Workspace
from controller.hardware.interface import DriverError, RobotDriver
from controller.kinematics.camera import DEFAULT_INTRINSICS, DEFAULT_VIEW
from controller.runtime.commands import Command, parse_command, world_twist
from controller.runtime.core_protocol import ControlCore, CoreOutput
from controller.runtime.lease import LeaseGate
from controller.runtime.motion import Motion
from controller.runtime.realtime import enter_realtime, leave_realtime
from controller.runtime.recording import Recorder
from controller.runtime.run_writer import write_event
from controller.runtime.safety import Supervisor, SupervisorEvent
from controller.runtime.telemetry import TelemetryBook, publish_tick
from controller.runtime.watchdog import RobotWatchdog

log = logging.getLogger(__name__)


class ControlLoop:
    """Args: ``core``, ``driver``; optional ``tracker``/``camera`` sources, ``rate_hz`` [Hz],
    ``record``: None (no recording), ``"runs"`` (one MCAP per trajectory start→stop) or
    ``"session"`` (one MCAP for the whole :meth:`run`); ``runs_dir`` overrides ``$FOVCAM_RUNS_DIR``;
    ``rt_priority``: SCHED_FIFO priority of the loop thread during :meth:`run` (0: normal priority).
    """

    def __init__(self, core: ControlCore, driver: RobotDriver, *, tracker=None, camera=None, rate_hz: float = 250.0,
                 system: str = "sim", workspace: Workspace | None = None, supervisor: Supervisor | None = None,
                 record: str | None = "runs", runs_dir=None, spin_s: float = 0.0005, pose_every: int = 5,
                 rt_priority: int = 50):
        self.core, self.driver, self.tracker, self.camera = core, driver, tracker, camera
        self.rate_hz, self.dt, self.spin_s, self.pose_every = rate_hz, 1.0 / rate_hz, spin_s, pose_every
        self.keys, self.workspace = Keys(system), workspace or Workspace()
        n = core.n
        self.supervisor = supervisor or Supervisor(getattr(core, "q_min", np.full(n, -np.inf)),
                                                   getattr(core, "q_max", np.full(n, np.inf)), core.q_dot_max, self.dt,
                                                   intrinsics=getattr(core, "intrinsics", DEFAULT_INTRINSICS))
        self.motion, self.mode = Motion(self.workspace), getattr(core, "mode", "kinematic")
        self.tip_est: np.ndarray | None = None  # the estimated tip [m] after the last tick
        self.camera_pose_est: np.ndarray | None = None  # the estimated camera pose (8,) after the last tick
        self.drill_rotation_est: np.ndarray | None = None  # the estimated drill rotation (4,) after the last tick
        self._tilt_limited = False  # the rotation teleop pressed against the tilt limit last tick
        self._qp_relaxed = False  # the task QP held violated rows last tick
        self.setup: Setup | None = None  # what runs (driver, camera, tracker kinds), published at 1 Hz
        self.record, self.runs_dir, self.recorder = record, runs_dir, None
        self.rt_priority = rt_priority
        self.inbox: queue.SimpleQueue[tuple[Command, str | None]] = queue.SimpleQueue()
        self.tick = self.overruns = self.event_seq = self.commands_rejected = 0
        self.period_s, self._last_start = 0.0, None
        self.lateness: collections.deque[float] = collections.deque(maxlen=int(rate_hz))  # tick start − deadline [s]
        self.durations: collections.deque[float] = collections.deque(maxlen=int(rate_hz))  # tick run time [s]
        self.timing_log: list[tuple[float, float]] | None = None  # a benchmark's list: (lateness, run time) [s] of every tick
        self.last_q_dot = np.zeros(n)
        self.last_state: State | None = None
        self.last_frames: Frames | None = None
        self.telemetry = TelemetryBook()  # what telemetry carries between ticks (FoV counts, last published)
        self.publishers: dict = {}  # key name -> JsonPublisher, while on the bus (attach_bus)
        self._session = self._queryable = self._token = None
        self._cmd_lock = threading.Lock()
        self._estop_view = False  # e-stop as seen by command validation (set/reset on acceptance)
        self.watchdog = RobotWatchdog()  # no fresh joint state: zero, stop, latch (controller.runtime.watchdog)
        self.events: collections.deque[Event] = collections.deque(maxlen=1000)

    # ------------------------------------------------------------------ bus
    def attach_bus(self, session) -> None:
        """Declare publishers, the ``cmd/**`` queryable and the ``alive`` liveliness token."""
        import zenoh

        from controller.bus.session import JsonPublisher, declare_json_queryable

        k = self.keys
        self._session = session
        self.publishers = {"state": JsonPublisher(session, k.state, priority=zenoh.Priority.REAL_TIME),
                           "frames": JsonPublisher(session, k.frames),
                           "tip": JsonPublisher(session, k.tip), "params": JsonPublisher(session, k.params),
                           # events carry sequence numbers: above the camera's priority, never blocking (DROP)
                           "events": JsonPublisher(session, k.events, priority=zenoh.Priority.DATA_HIGH),
                           "setup": JsonPublisher(session, k.setup),
                           "camera": JsonPublisher(session, k.camera_jpeg, encoding=zenoh.Encoding.IMAGE_JPEG,
                                                   express=False)}
        # cmd/lease; every command but estop needs the lease; its refusals count as rejected commands
        self.lease_gate = LeaseGate(k, self.handle_command, on_reject=self._count_rejected)
        self.lease_gate.start(session)
        self._queryable = declare_json_queryable(session, k.cmd_all, self.lease_gate)
        self._token = session.liveliness().declare_token(k.alive)

    def detach_bus(self) -> None:
        for obj in [self._token, self._queryable, *self.publishers.values()]:
            try:
                if obj is not None:
                    obj.undeclare()
            except Exception:
                log.exception("undeclare failed")
        self.publishers, self._token, self._queryable = {}, None, None
        if getattr(self, "lease_gate", None) is not None:
            self.lease_gate.stop()

    def _count_rejected(self) -> None:
        self.commands_rejected += 1

    def handle_command(self, key_or_name: str, payload: bytes | str | dict) -> Reply:
        """Validate a command (any thread) and queue it; the reply says accepted / why not.

        The motion state change is made here, under the lock, so that commands sent back to back
        (``load_trajectory`` then ``start``) validate against each other; the loop sees it at the
        top of its next tick, where the side effects (events, core, recording) are applied.
        """
        try:
            try:
                name = self.keys.command_name(key_or_name) if "/" in key_or_name else key_or_name
            except ValueError as e:
                raise ValidationError("command", str(e)) from None
            cmd = parse_command(name, payload, self.workspace, tip=self.tip_est)
            if cmd.axes == "camera" and self.camera_pose_est is None:
                raise ValidationError("axes", "camera axes refused: the camera pose is not known yet")
            if cmd.angular is not None and np.any(cmd.angular) and self.drill_rotation_est is None:
                raise ValidationError("angular", "rotation teleop refused: the drill pose is not known yet")
            with self._cmd_lock:
                self.motion.check(cmd, self._estop_view, self.tip_est)
                data = self.motion.approach_estimate(self.tip_est) if cmd.name in ("start", "resume") else {}
                if cmd.name == "estop":
                    self.supervisor.estop = True  # latch now; the event is emitted at the next tick
                    self._estop_view = True
                elif cmd.name == "estop_reset":
                    if self.watchdog.down:
                        raise ValidationError("driver", "joint states are stale: estop_reset refused until "
                                                        "they come back")
                    self._estop_view = False
                self.inbox.put((cmd, self.motion.apply(cmd)))
        except ValidationError as e:
            self.commands_rejected += 1
            return Reply.reject(e)
        except Exception as e:  # noqa: BLE001 - a validator bug must not lose the count or the reply
            self.commands_rejected += 1
            # text, not exc_info: this runs inside a Zenoh query callback (see bus.session)
            log.error("command %s: validation raised\n%s", key_or_name, traceback.format_exc())
            return Reply(False, f"internal error: {type(e).__name__}: {e}")
        if cmd.trajectory:
            data = {"points": len(cmd.trajectory), "duration_s": cmd.trajectory.duration}
        return Reply(True, "; ".join(cmd.notes), data)

    def emit(self, level: str, kind: str, message: str, t: float | None = None) -> Event:
        """Publish (and record) an event with the next sequence number."""
        ev = Event(self.event_seq, float(t if t is not None else self.driver_t), level, kind, message)
        self.event_seq += 1
        self.events.append(ev)
        (log.warning if level in ("warning", "error", "fault") else log.info)("event %s: %s", kind, message)
        if "events" in self.publishers:
            self.publishers["events"].put(ev)
        if self.recorder is not None:
            write_event(self.recorder, ev.to_dict())
        return ev

    def _sup_event(self, ev: SupervisorEvent | None) -> None:
        if ev is not None:
            self.emit(ev.level, ev.kind, ev.message)

    # ------------------------------------------------------------------ commands
    def _apply(self, cmd: Command, changed: str | None, now: float) -> None:
        sup = self.supervisor
        if cmd.name == "estop":
            self._sup_event(sup.trigger_estop())
        elif cmd.name == "estop_reset":
            self._sup_event(sup.reset_estop())
            self.core.reanchor()  # hold where the tip is now, not where it was asked to be
        elif cmd.name == "teleop":
            if not sup.estop:
                sup.teleop(world_twist(cmd, self.camera_pose_est, self.drill_rotation_est), now)
        elif cmd.name == "mode":
            self.core.set_mode(cmd.mode)
            self.core.reanchor()
            if cmd.mode != self.mode:
                self.emit("info", "mode", f"mode {self.mode} -> {cmd.mode}")
            self.mode = cmd.mode
        elif cmd.name == "reset_estimate":
            self.core.reset_estimate()
            self.emit("info", "reset_estimate", "parameter estimate reset to nominal")
        elif cmd.name == "load_trajectory":
            self.emit("info", "trajectory_loaded", f"{len(cmd.trajectory)} points, {cmd.trajectory.duration:.3f} s")
        if cmd.name in ("stop", "estop"):
            sup.stop_teleop()
        if changed:
            self.emit("info", "motion", f"motion -> {changed}")
            self._recording_transition(changed)

    def _recording_transition(self, status: str) -> None:
        if self.record != "runs":
            return
        if status == "running" and self.recorder is None:
            self._open_recorder({"kind": "trajectory", "points": len(self.motion.trajectory)})
        elif status in ("stopped", "done", "idle") and self.recorder is not None:
            self.recorder.finish({"end": status})
            self.recorder = None

    def _open_recorder(self, meta: dict) -> None:
        meta = {"system": self.keys.system, "rate_hz": self.rate_hz, "mode": self.mode,
                **({"setup": self.setup.to_dict()} if self.setup is not None else {}), **meta}
        self.recorder = Recorder(self.runs_dir, metadata=meta, run_view=self._run_view())
        log.info("recording run %s to %s", self.recorder.run_id, self.recorder.path)

    def _run_view(self):
        """The Foxglove view of this loop's rig: the core's camera (intrinsics, FoV cone, focus band) and stage."""
        from controller.foxglove.view import RunView

        c, P = self.core, getattr(self.core, "platform", None)
        return RunView(K=getattr(c, "intrinsics", DEFAULT_INTRINSICS), limits=getattr(c, "view", DEFAULT_VIEW),
                       stage=None if P is None else (P.stage_radius, P.stage_top_z))

    # ------------------------------------------------------------------ tick
    driver_t = 0.0

    def step(self) -> State:
        """One control tick; returns the published :class:`State`."""
        now = time.monotonic()
        with self._cmd_lock:
            while True:
                try:
                    self._apply(*self.inbox.get_nowait(), now)
                except queue.Empty:
                    break
            goal = self.motion.target(self.dt, self.tip_est)
            status = self.motion.status  # what this tick runs: a start applied later is the next tick's
            approach, self.motion.last_approach = self.motion.last_approach, None
        if approach is not None:
            self.emit("info", "approach", f"approach to the trajectory: {1e3 * approach.distance_m:.1f} mm in "
                                          f"{approach.duration_s:.2f} s at up to {1e3 * approach.peak_speed_m_s:.1f} mm/s")
        sup = self.supervisor
        try:
            js = self.driver.read()
        except DriverError as e:
            self._driver_lost(e, now)
            return self.last_state
        self._sup_event(self.watchdog.good(now))
        self.driver_t = t = float(js.t)
        target, progress = goal.position, goal.progress
        if goal.finished:
            self.emit("info", "motion", "motion -> done")
            self._recording_transition("done")
        twist, ev = sup.teleop_velocity(now)  # (v [m/s], ω [rad/s]) in the world, or None
        self._sup_event(ev)
        tip_v, tip_w = (None, None) if twist is None else (twist[:3], twist[3:])
        if target is not None:
            tip_v, tip_w = goal.velocity, None  # the target's own velocity is the feed-forward
        result, frame_t = self.tracker.latest() if self.tracker is not None else (None, None)
        meas = sup.gate_measurement(result, frame_t, t)
        try:
            out = self.core.step(t, js.q, target, tip_v, meas, frame_t if meas is not None else None,
                                 tip_rotation=goal.rotation if target is not None else None, tip_angular=tip_w)
        except Exception as e:
            log.debug("core.step raised", exc_info=True)
            out = CoreOutput(np.full(self.core.n, np.nan), f"exception: {type(e).__name__}: {e}", {})
        tip = out.metrics.get("tip_position_est")
        self.tip_est = None if tip is None else np.asarray(tip, dtype=float)
        pose = out.metrics.get("camera_pose")
        self.camera_pose_est = None if pose is None else np.asarray(pose, dtype=float)
        drill = out.metrics.get("tip_pose_est")
        self.drill_rotation_est = None if drill is None else np.asarray(drill[:4], dtype=float)
        self._tilt_event(bool(out.metrics.get("drill_tilt_limited")))
        self._relaxed_event(bool(out.metrics.get("task_qp_relaxed")))
        q_dot, ev = sup.filter(js.q, out.q_dot, out.status, out.detail)
        self._sup_event(ev)
        self._send(q_dot)
        state = publish_tick(self, t, js, q_dot, target, progress, out.metrics, result, frame_t, status)
        self.tick += 1
        return state

    def _driver_lost(self, error: DriverError, now: float) -> None:
        """A tick without a fresh joint state: zero at once; the watchdog's rule (controller.runtime.watchdog)."""
        self.driver_t += self.dt
        self._send(np.zeros(self.core.n))
        ev, latch = self.watchdog.lost(now, error)
        self._sup_event(ev)
        if latch:
            with self._cmd_lock:
                self.supervisor.estop, self._estop_view = True, True
                changed = self.motion.apply(Command("estop"))
            self.supervisor.stop_teleop()
            if changed:
                self.emit("info", "motion", f"motion -> {changed}")
                self._recording_transition(changed)
        self.tick += 1

    def _tilt_event(self, limited: bool) -> None:
        """One warning when the rotation teleop reaches the tilt limit (not one per tick it stays there)."""
        if limited and not self._tilt_limited:
            tilt = getattr(self.core, "max_drill_tilt_deg", MAX_DRILL_TILT_DEG)
            self.emit("warning", "tilt_limit", f"drill tilt limit reached: the drill axis stays within {tilt:.0f}° "
                                               "of its start axis (tilt back, or turn about the drill axis)")
        self._tilt_limited = limited

    def _relaxed_event(self, relaxed: bool) -> None:
        """One warning when the task QP starts holding violated rows (their recovery at the VFI gain asked for
        more than the velocity caps allow), not one per tick it goes on."""
        if relaxed and not self._qp_relaxed:
            self.emit("warning", "qp_relaxed", "task QP: a violated constraint could not be recovered within the "
                                               "velocity caps; its rows are held (no further violation) until it can")
        self._qp_relaxed = relaxed

    def _send(self, q_dot: np.ndarray) -> None:
        try:
            self.driver.command(q_dot)
            self.last_q_dot = q_dot
        except Exception as e:  # noqa: BLE001
            self._sup_event(SupervisorEvent("fault", "driver", f"command failed: {e}"))

    # ------------------------------------------------------------------ timing
    def _enter_realtime(self) -> None:
        """Give the loop thread real-time priority and take start-up objects out of the GC's view.

        ``gc.freeze()`` moves everything allocated at start-up (torch, numba, the model) to the
        permanent generation, so a full collection cannot stall a tick for tens of ms.
        """
        gc.freeze()  # O(1): no collection first, which would delay the first tick by up to ~0.1 s
        self.realtime = enter_realtime(self.rt_priority)

    def _leave_realtime(self) -> None:
        gc.unfreeze()
        if getattr(self, "realtime", False):
            leave_realtime()
            self.realtime = False

    def run(self, duration_s: float | None = None, stop: threading.Event | None = None) -> dict:
        """Run ticks at ``rate_hz`` until ``duration_s`` [s] of wall time or ``stop`` is set."""
        stop = stop or threading.Event()
        if self.record == "session" and self.recorder is None:
            self._open_recorder({"kind": "session"})
        if hasattr(self.core, "warm_up"):
            self.core.warm_up()  # first calls (compiled kernels, QP set-up) before the clock starts
        self._enter_realtime()
        # a SCHED_FIFO thread wakes within tens of µs: a shorter spin leaves the core to the others
        period, spin = self.dt, (min(self.spin_s, 0.0002) if self.realtime else self.spin_s)
        t_start = next_t = time.perf_counter()
        self.emit("info", "started", f"controller loop at {self.rate_hz:g} Hz")
        try:
            while not stop.is_set() and (duration_s is None or time.perf_counter() - t_start < duration_s):
                delay = next_t - time.perf_counter()
                if delay > spin:
                    time.sleep(delay - spin)
                while time.perf_counter() < next_t:
                    time.sleep(0)  # spin, releasing the GIL for the Zenoh callback threads
                begin = time.perf_counter()
                late = begin - next_t
                self.lateness.append(late)
                if self._last_start is not None:
                    self.period_s = begin - self._last_start
                self._last_start = begin
                self.step()
                next_t += period
                end = time.perf_counter()
                self.durations.append(end - begin)
                if self.timing_log is not None:
                    self.timing_log.append((late, end - begin))
                if end > next_t:
                    missed = int((end - next_t) // period) + 1
                    self.overruns += missed
                    next_t += missed * period
        finally:
            self._leave_realtime()
            self._send(np.zeros(self.core.n))
            self.finish_recording({"end": "loop_exit"})
        return {"ticks": self.tick, "overruns": self.overruns, "wall_s": time.perf_counter() - t_start}

    def finish_recording(self, extra: dict | None = None) -> dict | None:
        if self.recorder is None:
            return None
        rec, self.recorder = self.recorder, None
        return rec.finish(extra)

    def close(self) -> None:
        self._send(np.zeros(self.core.n))
        self.finish_recording({"end": "close"})
        self.detach_bus()
        self.driver.close()
