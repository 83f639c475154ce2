"""The 3D view (viser, its own thread, 127.0.0.1 only, share-URL request disabled).

The only place that converts bus poses (vec8 unit dual quaternions) to viser's ``wxyz`` /
``position`` [m]. Scene: work stage (cylinder r = 0.05 m, top z = 0.10 m), per branch a radial rail
and carriage, the COBOTTA as capsule-like cylinders between frame origins with joint spheres, the
drill (R1) and the camera body, frustum with the live image and the θ_safe = 0.55° FoV cone (R2);
the planned and executed tip paths; in sim a translucent ghost of the estimated model.

Frame origins come from ``State.frames_true`` / ``frames_est`` (20 × vec8, see
:class:`controller.bus.messages.State`). When the core does not send them (the stub core), a
schematic pose is synthesised from the tip and camera aim point so the view still moves; the GUI
says so ("schematic").
"""

from __future__ import annotations

import collections
import contextlib
import io
import logging
import math
import threading
import time

import numpy as np

from controller import dq

log = logging.getLogger(__name__)

THETA_SAFE = math.radians(0.55)
FOCUS_M = 0.405
COLORS = {
    "r1": (70, 130, 200),
    "r2": (200, 120, 60),
    "rail": (120, 120, 120),
    "stage": (170, 170, 160),
    "drill": (230, 200, 60),
    "camera": (40, 40, 40),
    "planned": (60, 200, 90),
    "executed": (230, 60, 200),
    "cone": (255, 40, 40),
}


def pose_to_viser(x) -> tuple[np.ndarray, np.ndarray]:
    """vec8 unit dual quaternion(s) (..., 8) -> (wxyz (..., 4), position (..., 3) [m])."""
    x = np.asarray(x, float)
    return dq.rotation(x), dq.translation(x)[..., 1:4]


def quat_from_z(v: np.ndarray) -> np.ndarray:
    """wxyz of the shortest rotation taking +z to the direction ``v`` (3,)."""
    v = v / (np.linalg.norm(v) + 1e-12)
    w = 1.0 + v[2]
    if w < 1e-9:
        return np.array([0.0, 1.0, 0.0, 0.0])
    q = np.array([w, -v[1], v[0], 0.0])
    return q / np.linalg.norm(q)


def quat_mul(a, b) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


ROT_X_PI = np.array([0.0, 1.0, 0.0, 0.0])  # camera optical axis −k -> viser frustum +z


def schematic_frames(tip: np.ndarray, aim: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """Stand-in frame origins (20, 3) and rotations for a core without ``frames_*`` (stub only)."""
    out, rots = [], []
    u = np.array([math.cos(math.radians(40)), 0.0, math.sin(math.radians(40))])
    for sign, eff, up in ((-1.0, tip, 0.09), (1.0, None, 0.0)):
        if eff is None:  # camera 0.405 m from the aim point, looking down ≈ 40° from the R2 side
            eff = aim + FOCUS_M * u
        c = np.array([sign * (0.30 if sign < 0 else 0.60), 0.0, 0.0])
        sh = c + [0, 0, 0.18 + (0.24 if sign > 0 else 0.0)]
        flange = eff + ([0, 0, up] if sign < 0 else 0.075 * u)
        el = sh + 0.5 * (flange - sh) + [0, 0, 0.12]
        pts = [
            np.zeros(3),
            np.zeros(3),
            c,
            c + [0, 0, 0.09],
            sh,
            el,
            el + 0.5 * (flange - el),
            flange + [0, 0, 0.03],
            flange,
            eff,
        ]
        out += pts
        if sign < 0:
            rots += [np.array([0.0, 1.0, 0.0, 0.0])] * 10  # drill +k pointing down to the tip
        else:
            rots += [quat_from_z(u)] * 10  # camera +k back along the view line: −k looks at the aim
    return np.array(out), rots


def cone_mesh(half_angle: float, length: float, n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """Open cone, apex at the origin, axis +z, ``length`` [m]: (vertices, faces)."""
    r = length * math.tan(half_angle)
    ang = np.linspace(0, 2 * math.pi, n, endpoint=False)
    v = np.vstack([[0, 0, 0], np.stack([r * np.cos(ang), r * np.sin(ang), np.full(n, length)], 1)])
    f = np.array([[0, 1 + i, 1 + (i + 1) % n] for i in range(n)])
    return v.astype(np.float32), f.astype(np.uint32)


class _Model:
    """Nodes of one model (true or ghost) of both branches."""

    LINKS = [(2, 3), (3, 4), (4, 5), (5, 6), (6, 7), (7, 8)]

    def __init__(self, scene, root: str, opacity: float | None):
        self.links, self.joints = [], []
        for b, col in ((0, COLORS["r1"]), (1, COLORS["r2"])):
            for i, _ in enumerate(self.LINKS):
                self.links.append(
                    scene.add_cylinder(
                        f"{root}/b{b}/link{i}",
                        radius=0.018 - 0.0015 * i,
                        height=1.0,
                        color=col,
                        opacity=opacity,
                    )
                )
            for i in range(2, 9):
                self.joints.append(
                    scene.add_icosphere(
                        f"{root}/b{b}/joint{i}", radius=0.022, color=col, opacity=opacity, subdivisions=2
                    )
                )
        self.rails = [
            scene.add_box(
                f"{root}/b{b}/rail", dimensions=(1, 0.04, 0.01), color=COLORS["rail"], opacity=opacity
            )
            for b in (0, 1)
        ]
        self.carriages = [
            scene.add_box(
                f"{root}/b{b}/carriage", dimensions=(0.08, 0.08, 0.03), color=COLORS["rail"], opacity=opacity
            )
            for b in (0, 1)
        ]
        self.drill = scene.add_cylinder(
            f"{root}/b0/drill", radius=0.004, height=1.0, color=COLORS["drill"], opacity=opacity
        )
        self.cam_body = scene.add_box(
            f"{root}/b1/camera_body", dimensions=(0.03, 0.03, 1.0), color=COLORS["camera"], opacity=opacity
        )
        self.cam = scene.add_frame(f"{root}/camera", show_axes=False)

    @staticmethod
    def _span(h, p0, p1) -> None:
        d = p1 - p0
        h.position, h.wxyz = 0.5 * (p0 + p1), quat_from_z(d)
        h.scale = (1.0, 1.0, max(float(np.linalg.norm(d)), 1e-4))

    def update(self, P: np.ndarray, cam_wxyz: np.ndarray) -> None:
        """``P`` (20, 3) frame origins [m]; ``cam_wxyz`` rotation of R2's effector (camera) frame."""
        for b in (0, 1):
            o = P[10 * b : 10 * b + 10]
            for i, (a, c) in enumerate(self.LINKS):
                self._span(self.links[6 * b + i], o[a], o[c])
            for i in range(2, 9):
                self.joints[7 * b + i - 2].position = o[i]
            base, carriage = o[0] * [1, 1, 0], o[2] * [1, 1, 0]
            d = carriage - base
            L = float(np.linalg.norm(d[:2]))
            self.rails[b].position = 0.5 * (base + carriage) + [0, 0, 0.005]
            self.rails[b].wxyz = np.array(
                [math.cos(0.5 * math.atan2(d[1], d[0])), 0, 0, math.sin(0.5 * math.atan2(d[1], d[0]))]
            )
            self.rails[b].scale = (max(L, 1e-3), 1.0, 1.0)
            self.carriages[b].position = carriage + [0, 0, 0.02]
        self._span(self.drill, P[8], P[9])
        self._span(self.cam_body, P[18], P[19])
        self.cam.position, self.cam.wxyz = P[19], cam_wxyz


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
    ):
        import viser

        self.only_when_watched = only_when_watched
        self.store, self.frames, self.rate_hz, self.image_hz = store, frames, rate_hz, image_hz
        with contextlib.redirect_stdout(io.StringIO()):  # its banner names the internal, unauthenticated port
            self.server = viser.ViserServer(host="127.0.0.1", port=port, label="fovcam", verbose=False)
        self.server.request_share_url = lambda *a, **k: None  # close the public share-tunnel hole
        self.server.gui.configure_theme(show_share_button=False, dark_mode=True)
        sc = self.server.scene
        sc.set_up_direction("+z")
        sc.add_grid("/grid", width=1.6, height=1.0, cell_size=0.05, position=(0.15, 0, 0))
        sc.add_cylinder("/stage", radius=0.05, height=0.10, color=COLORS["stage"], position=(0, 0, 0.05))
        self.true = _Model(sc, "/true", None)
        self.ghost = _Model(sc, "/ghost", 0.3)
        self.ghost_visible = False
        self._set_ghost(False)
        self.frustum = sc.add_camera_frustum(
            "/true/camera/frustum",
            fov=math.radians(30),  # opening exaggerated
            aspect=16 / 9,
            scale=0.04,  # (true FoV ≈ 1.6°: the red cone) color=(20, 20, 20), wxyz=ROT_X_PI,
            variant="wireframe",
        )
        v, f = cone_mesh(THETA_SAFE, FOCUS_M)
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

    def get_port(self) -> int:
        return self.server.get_port()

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
                s = self.store.get("state")
                key = (
                    None
                    if s is None
                    else (
                        s.tip_position_true,
                        s.tip_position_est,
                        s.camera_pose,
                        s.frames_true,
                        s.frames_est,
                        s.motion,
                    )
                )
                if s is not None and key != last_key:  # nothing moved: no messages
                    last_key = key
                    with self.server.atomic():
                        self._update(s)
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

    def _update(self, s) -> None:
        tip = s.tip_position_true or s.tip_position_est
        if s.frames_true is not None:
            wxyz, P = pose_to_viser(s.frames_true)
            cam_wxyz, schematic = wxyz[19], False
        elif tip is not None and s.camera_pose is not None:
            P, rots = schematic_frames(np.asarray(tip), pose_to_viser(s.camera_pose)[1])
            cam_wxyz, schematic = rots[19], True
        else:
            return
        self.true.update(P, cam_wxyz)
        if s.frames_est is not None:
            we, Pe = pose_to_viser(s.frames_est)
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
