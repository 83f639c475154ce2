"""``fovcam foxglove``: one system's bus traffic served live over the Foxglove WebSocket protocol
(the ``foxglove-sdk`` server), on the same channels as a recorded run (:mod:`.channels`), so one
Foxglove layout (deploy/foxglove/layout.json) opens both.

Read-only: the server advertises no capability (no client publishing, parameters or services),
so a Foxglove client can only subscribe; it never reaches ``cmd/*``. It binds 127.0.0.1 by default
(docs/foxglove.md: the SSH tunnel for a remote viewer).

Bus key → channels: ``state`` → ``/joint_states``, ``/fov_metrics``, ``/camera/pose`` (at most
:data:`STATE_HZ` of controller time); ``frames`` → ``/tf``, ``/scene``, ``/camera/calibration``;
``camera/jpeg`` → ``/camera/compressed``; ``tip`` → ``/tracker``, ``/camera/annotations``;
``params`` → ``/params``; ``events`` → ``/events``, ``/log``. Log times are controller time [s].
"""

from __future__ import annotations

import logging
import threading

from controller.bus.fields import ValidationError
from controller.bus.keys import Keys
from controller.bus.messages import Event, Frames, Params, State, Tip, parse_camera_attachment
from controller.foxglove.channels import FOV_FIELDS, PARAMS_FIELDS, RunChannels
from controller.foxglove.view import (
    RunView,
    image,
    joint_states,
    pose_in_frame,
    row,
    write_event,
    write_tracker,
    write_view,
)

log = logging.getLogger(__name__)

__all__ = ["FoxgloveBridge", "LiveSink", "STATE_HZ", "DEFAULT_PORT"]

STATE_HZ = 50.0  # state-derived channels, per second of controller time
DEFAULT_PORT = 8765  # Foxglove's default WebSocket port


class LiveSink:
    """A sink for :mod:`.view` that logs at once (callables built on the caller's thread), one at a time."""

    def __init__(self, channels: RunChannels, view: RunView | None = None):
        self.channels, self.view = channels, view or RunView()
        self._lock = threading.Lock()

    def write(self, topic: str, t: float, msg) -> None:
        with self._lock:
            self.channels.log(topic, t, msg() if callable(msg) else msg)


class FoxgloveBridge:
    """Subscribe to ``fovcam/<system>/...`` on ``session`` and serve it on ``host:port`` (0: any free port);
    ``view``: the rig it draws (:class:`~controller.foxglove.view.RunView`; None: the paper's)."""

    def __init__(self, session, system: str = "sim", host: str = "127.0.0.1", port: int = DEFAULT_PORT,
                 view: RunView | None = None):
        import foxglove

        self.keys = Keys(system)
        ctx = foxglove.Context()
        self.sink = LiveSink(RunChannels(ctx), view)
        self.server = foxglove.start_server(name=f"fovcam {system}", host=host, port=port, context=ctx,
                                            capabilities=[])
        self._next_state_t = float("-inf")
        self._predicted = None  # the estimated model's tip pixel (u, v) [px] of the latest state
        self.errors = 0  # malformed samples dropped
        k = self.keys
        self._subs = [session.declare_subscriber(key, self._guard(fn)) for key, fn in (
            (k.state, self._state), (k.frames, self._frames), (k.camera_jpeg, self._camera), (k.tip, self._tip),
            (k.params, self._params), (k.events, self._event))]

    @property
    def port(self) -> int:
        return self.server.port

    def _guard(self, fn):
        def cb(sample):
            try:
                fn(sample)
            except (ValidationError, ValueError, KeyError) as e:
                self.errors += 1
                if self.errors in (1, 10, 100) or self.errors % 1000 == 0:
                    log.warning("dropped a malformed %s sample (%d so far): %s", sample.key_expr, self.errors, e)
        return cb

    def _state(self, sample) -> None:
        s = State.from_json(sample.payload.to_bytes())
        self._predicted = s.tip_pixel_est
        if s.t < self._next_state_t and s.t >= self._next_state_t - 1.0 / STATE_HZ:
            return
        self._next_state_t = s.t + 1.0 / STATE_HZ
        sink, t = self.sink, s.t
        sink.write("/joint_states", t, joint_states(t, s.q, s.q_dot))
        sink.write("/fov_metrics", t, row(t, {k: getattr(s, k, None) for k in FOV_FIELDS if k != "collision"},
                                          FOV_FIELDS, "/fov_metrics"))
        if s.camera_pose is not None:
            sink.write("/camera/pose", t, pose_in_frame(t, s.camera_pose))
        tip = s.tip_position_true if s.tip_position_true is not None else s.tip_position_est
        if tip is not None:
            sink.view.tip_path.append(tip)

    def _frames(self, sample) -> None:
        f = Frames.from_json(sample.payload.to_bytes())
        write_view(self.sink, f.t, f.frames_est, f.frames_true)

    def _camera(self, sample) -> None:
        a = parse_camera_attachment(sample.attachment.to_bytes()) if sample.attachment is not None else {}
        image(self.sink, float(a.get("t_sim", 0.0)), sample.payload.to_bytes(), a.get("width"), a.get("height"))

    def _tip(self, sample) -> None:
        tip = Tip.from_json(sample.payload.to_bytes())
        write_tracker(self.sink, tip.frame_t, tip.u, tip.v, tip.confidence, tip.visible, tip.frame_t, self._predicted)

    def _params(self, sample) -> None:
        p = Params.from_json(sample.payload.to_bytes())
        r = row(p.t, {"error": p.error}, PARAMS_FIELDS, "/params")
        r["a_hat"] = list(p.a_hat)
        self.sink.write("/params", p.t, r)

    def _event(self, sample) -> None:
        write_event(self.sink, Event.from_json(sample.payload.to_bytes()).to_dict())

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self.server.stop()
        self.sink.channels.close()
