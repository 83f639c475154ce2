"""Scene pieces for :mod:`server.scene`: colours, the robot model's viser nodes, the FoV cone
mesh and the schematic stand-in frames. Everything here works on positions [m] and ``wxyz``
quaternions already converted by :func:`server.scene.pose_to_viser`."""

from __future__ import annotations

import math

import numpy as np

from controller.kinematics.camera import FOCUS_DISTANCE_M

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
    "workspace": (90, 160, 255),
}


def quat_from_z(v: np.ndarray) -> np.ndarray:
    """wxyz of the shortest rotation taking +z to the direction ``v`` (3,)."""
    v = v / (np.linalg.norm(v) + 1e-12)
    w = 1.0 + v[2]
    if w < 1e-9:
        return np.array([0.0, 1.0, 0.0, 0.0])
    q = np.array([w, -v[1], v[0], 0.0])
    return q / np.linalg.norm(q)


ROT_X_PI = np.array([0.0, 1.0, 0.0, 0.0])  # camera optical axis −k -> viser frustum +z


def schematic_frames(tip: np.ndarray, aim: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """Stand-in frame origins (20, 3) and rotations for a core without ``frames_*`` (stub only)."""
    out, rots = [], []
    u = np.array([math.cos(math.radians(40)), 0.0, math.sin(math.radians(40))])
    for sign, eff, up in ((-1.0, tip, 0.09), (1.0, None, 0.0)):
        if eff is None:  # camera 0.405 m from the aim point, looking down ≈ 40° from the R2 side
            eff = aim + FOCUS_DISTANCE_M * u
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


def workspace_segments(ws, n: int = 48, posts: int = 8) -> np.ndarray:
    """Line segments (k, 2, 3) [m] of the tip workspace ``ws`` (a
    :class:`~controller.control.trajectory.Workspace` cylinder): its bottom and top circles and
    ``posts`` vertical edges."""
    a = np.linspace(0.0, 2 * np.pi, n + 1)
    cx, cy = ws.center_xy
    ring = np.stack([cx + ws.radius_m * np.cos(a), cy + ws.radius_m * np.sin(a)], 1)
    segs = []
    for z in (ws.z_min_m, ws.z_max_m):
        p = np.column_stack([ring, np.full(n + 1, z)])
        segs.append(np.stack([p[:-1], p[1:]], 1))
    b = np.linspace(0.0, 2 * np.pi, posts, endpoint=False)
    xy = np.stack([cx + ws.radius_m * np.cos(b), cy + ws.radius_m * np.sin(b)], 1)
    segs.append(np.stack([np.column_stack([xy, np.full(posts, ws.z_min_m)]),
                          np.column_stack([xy, np.full(posts, ws.z_max_m)])], 1))
    return np.concatenate(segs)


def cone_mesh(half_angle: float, length: float, n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """Open cone, apex at the origin, axis +z, ``length`` [m]: (vertices, faces)."""
    r = length * math.tan(half_angle)
    ang = np.linspace(0, 2 * math.pi, n, endpoint=False)
    v = np.vstack([[0, 0, 0], np.stack([r * np.cos(ang), r * np.sin(ang), np.full(n, length)], 1)])
    f = np.array([[0, 1 + i, 1 + (i + 1) % n] for i in range(n)])
    return v.astype(np.float32), f.astype(np.uint32)


class Model:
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
