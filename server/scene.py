"""The 3D view (viser, its own thread, share-URL request disabled, no TCP port by default).

viser serves its client and WebSocket on a Unix socket in a fresh 0700 directory (only this user
can connect; no web page can reach it, as a page can only open TCP connections), which the
authenticated same-origin proxy (:mod:`server.viser_proxy`) is the only way to. viser 1.1 binds
with ``websockets.asyncio.server.serve(handler, host, port)``; :func:`viser_on_unix_socket` routes
that one call to a Unix socket while the server starts. ``port > 0`` binds TCP 127.0.0.1:port
instead (debugging only: any local process or web page can then reach viser without auth).

The only place that converts bus poses (vec8 unit dual quaternions) to viser's ``wxyz`` /
``position`` [m]. Scene: work stage (cylinder r = 0.05 m, top z = 0.10 m), per branch a radial rail
and carriage, the COBOTTA as capsule-like cylinders between frame origins with joint spheres, the
drill (R1) and the camera body, frustum with the live image and the θ_safe FoV cone (R2);
the planned and executed tip paths; in sim a translucent ghost of the estimated model.

Frame origins come from the ``frames`` key (``Frames.frames_true`` / ``frames_est``, 20 × vec8, see
:class:`controller.bus.messages.Frames`). When the core does not send them (the stub core), a
schematic pose is synthesised from the tip and camera aim point so the view still moves; the GUI
says so ("schematic").
"""

from __future__ import annotations

import collections
import contextlib
import io
import logging
import math
import os
import shutil
import tempfile
import threading
import time

import numpy as np

from controller.kinematics import dq
from controller.kinematics.camera import DEFAULT_VIEW
from server.config import console_work_area
from server.scene_parts import (
    COLORS,
    ROT_X_PI,
    Model,
    cone_mesh,
    schematic_frames,
    workspace_segments,
)

log = logging.getLogger(__name__)


_SERVE_LOCK = threading.Lock()


@contextlib.contextmanager
def viser_on_unix_socket(path: str):
    """While active, websockets' asyncio ``serve(handler, host, port, **kw)`` listens on the Unix
    socket ``path`` instead (host and port ignored). One at a time (a lock)."""
    import websockets.asyncio.server as wss

    orig = wss.serve

    def serve(handler, host=None, port=None, **kw):
        return orig(handler, unix=True, path=path, **kw)

    with _SERVE_LOCK:
        wss.serve = serve
        try:
            yield
        finally:
            wss.serve = orig


def pose_to_viser(x) -> tuple[np.ndarray, np.ndarray]:
    """vec8 unit dual quaternion(s) (..., 8) -> (wxyz (..., 4), position (..., 3) [m])."""
    x = np.asarray(x, float)
    return dq.rotation(x), dq.translation(x)[..., 1:4]


class Scene:
    """Owns the viser server and a refresh thread at ``rate_hz`` (≤ 30 Hz) reading ``store``."""

    def __init__(
        self,
        store,
        frames,
        rate_hz: float = 30.0,
        image_hz: float = 4.0,
        port: int = 0,
        only_when_watched: bool = True,
        work_area=None,
        view=None,
    ):
        """``work_area``: the rig's stage and workspace (:func:`server.config.console_work_area`), ``view``: its
        camera's FoV cone and focus distance (:class:`~controller.kinematics.camera.ViewLimits`); None: the paper's."""
        import viser

        self.only_when_watched = only_when_watched
        self.store, self.frames, self.rate_hz, self.image_hz = store, frames, rate_hz, image_hz
        self.socket_dir = None if port else tempfile.mkdtemp(prefix="fovcam-viser-")  # mode 0700
        self.socket_path = os.path.join(self.socket_dir, "viser.sock") if self.socket_dir else None
        bind = viser_on_unix_socket(self.socket_path) if self.socket_path else contextlib.nullcontext()
        with bind, contextlib.redirect_stdout(io.StringIO()):  # its banner names the internal address
            self.server = viser.ViserServer(host="127.0.0.1", port=port, label="fovcam", verbose=False)
        self.server.request_share_url = lambda *a, **k: None  # close the public share-tunnel hole
        self.server.gui.configure_theme(show_share_button=False, dark_mode=True)
        sc = self.server.scene
        sc.set_up_direction("+z")
        sc.add_grid("/grid", width=1.6, height=1.0, cell_size=0.05, position=(0.15, 0, 0))
        work_area = work_area or console_work_area()
        radius, top = work_area.stage
        sc.add_cylinder("/stage", radius=radius, height=top, color=COLORS["stage"], position=(0, 0, top / 2))
        # the tip workspace (GET /api/v1/workspace): where trajectories may go
        sc.add_line_segments("/workspace", workspace_segments(work_area.workspace), COLORS["workspace"],
                             thickness=0.0008)
        self.true = Model(sc, "/true", None)
        self.ghost = Model(sc, "/ghost", 0.3)
        self.ghost_visible = False
        self._set_ghost(False)
        self.frustum = sc.add_camera_frustum(
            "/true/camera/frustum",
            fov=math.radians(30),  # opening exaggerated
            aspect=16 / 9,
            scale=0.04,  # (true FoV ≈ 1.6°: the red cone) color=(20, 20, 20), wxyz=ROT_X_PI,
            variant="wireframe",
        )
        view = view or DEFAULT_VIEW
        v, f = cone_mesh(view.theta_safe, view.focus_distance)
        self.cone = sc.add_mesh_simple(
            "/true/camera/fov_cone", v, f, color=COLORS["cone"], opacity=0.45, wxyz=ROT_X_PI, side="double"
        )
        self.planned = sc.add_line_segments(
            "/path/planned", np.zeros((1, 2, 3)), COLORS["planned"], thickness=0.0015, visible=False
        )
        self.executed = sc.add_line_segments(
            "/path/executed", np.zeros((1, 2, 3)), COLORS["executed"], thickness=0.002, visible=False
        )
        self.tip_true = sc.add_icosphere("/tip_true", radius=0.003, color=(255, 255, 255))
        self._note_text = "**fovcam** 3D view: waiting for state"
        self.note = self.server.gui.add_markdown(self._note_text)
        self.path: collections.deque = collections.deque(maxlen=3000)
        self.updates = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="scene", daemon=True)
        self._thread.start()

    def get_port(self) -> int | None:
        """viser's TCP port, or None when it listens on :attr:`socket_path` (the default)."""
        return None if self.socket_path else self.server.get_port()

    def _set_ghost(self, on: bool) -> None:
        m = self.ghost
        for h in [*m.links, *m.joints, *m.rails, *m.carriages, m.drill, m.cam_body]:
            h.visible = on
        self.ghost_visible = on

    def set_planned(self, position: np.ndarray) -> None:
        """Draw the planned tip path, ``position`` (N, 3) [m]."""
        p = np.asarray(position, float).reshape(-1, 3)
        if len(p) >= 2:
            self.planned.points = np.stack([p[:-1], p[1:]], 1)
            self.planned.visible = True
        self.path.clear()

    def _run(self) -> None:
        period, last_key, last_img, last_path = 1.0 / self.rate_hz, None, 0.0, 0.0
        next_t = time.monotonic()
        while not self._stop.is_set():
            next_t += period
            try:
                now = time.monotonic()
                if (
                    self.only_when_watched and not self.server.get_clients()
                ):  # nobody watching: skip (a new client gets the last pose,
                    self._stop.wait(period)  # then live updates within one period)
                    next_t = time.monotonic()
                    continue
                s, f = self.store.get("state"), self.store.get("frames")
                key = (
                    None
                    if s is None
                    else (s.tip_position_true, s.tip_position_est, s.camera_pose, s.motion, f and f.t)
                )
                if s is not None and key != last_key:  # nothing moved: no messages
                    last_key = key
                    with self.server.atomic():
                        self._update(s, f)
                        if now - last_path > 0.2 and len(self.path) >= 2:
                            p = np.asarray(self.path)
                            self.executed.points = np.stack([p[:-1], p[1:]], 1)
                            self.executed.visible = True
                            last_path = now
                    self.updates += 1
                if now - last_img > 1.0 / self.image_hz and self.frames.jpeg is not None:
                    last_img = now
                    self._update_image(self.frames.jpeg)
            except Exception:  # noqa: BLE001 - a bad sample must not kill the view
                log.exception("scene update failed")
            self._stop.wait(max(0.0, next_t - time.monotonic()))
            if next_t < time.monotonic() - period:
                next_t = time.monotonic()

    def _update(self, s, f) -> None:
        """Move the scene to state ``s`` and frame poses ``f`` (a :class:`Frames` or None)."""
        tip = s.tip_position_true or s.tip_position_est
        if f is not None and f.frames_true is not None:
            wxyz, P = pose_to_viser(f.frames_true)
            cam_wxyz, schematic = wxyz[19], False
        elif tip is not None and s.camera_pose is not None:
            P, rots = schematic_frames(np.asarray(tip), pose_to_viser(s.camera_pose)[1])
            cam_wxyz, schematic = rots[19], True
        else:
            return
        self.true.update(P, cam_wxyz)
        if f is not None:
            we, Pe = pose_to_viser(f.frames_est)
            self.ghost.update(Pe, we[19])
            if not self.ghost_visible:
                self._set_ghost(True)
        if tip is not None:
            tip = np.asarray(tip)
            self.tip_true.position = tip
            if s.motion == "running" and (not self.path or np.linalg.norm(tip - self.path[-1]) > 2e-4):
                self.path.append(tip)
        note = f"**fovcam** 3D view: motion {s.motion}" + (
            " (schematic arms: core sends no frames)" if schematic else ""
        )
        if note != self._note_text:
            self.note.content = self._note_text = note

    def _update_image(self, jpeg: bytes) -> None:
        import cv2

        img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            return
        h, w = img.shape[:2]
        img = cv2.resize(img, (320, max(1, int(320 * h / w))), interpolation=cv2.INTER_AREA)
        self.frustum.aspect = w / h
        self.frustum.image = img[:, :, ::-1]

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()
        if self.socket_dir:
            shutil.rmtree(self.socket_dir, ignore_errors=True)
