r"""Pinhole model of R2's microscope camera: pixel <-> line direction, projection, FoV test.

Camera frame as in the paper: a centre-adjusted pixel (u, v) is the point ``u s_x i + v s_y j − f k``
of the camera (R2 effector) frame, so the optical axis is −k. ``u`` grows with the image column,
``v`` with the image row (both measured from the principal point), so an image pixel (col, row)
has ``u = col − c_x``, ``v = row − c_y``.

Lens distortion (``Intrinsics.distortion``, ROS/OpenCV plumb-bob ``k1, k2, p1, p2, k3``, default none):
the controller works in *undistorted* coordinates. :func:`project_camera`, :func:`project`, the
real-FoV rectangle (:func:`in_real_fov`) and the θ_safe cone are the pinhole camera's; a pixel
measured in the image is undistorted (:func:`undistort_uv`, ``cv2.undistortPoints`` semantics)
before :func:`pixel_to_line` builds the measured line; :func:`distort_uv` and
:func:`project_points` give where a point appears in the (distorted) image, for overlays.

Default intrinsics: 1920×1080 image, principal point at the centre, square pixels and
``f / s = 375 / tan(0.55°) ≈ 39 063 px``, so that the θ_safe = 0.55° cone touches the top and
bottom edges of the centred 1150×750 "real FoV" rectangle (the paper's). At the 0.405 m
focus distance one pixel is 0.405 / 39 063 ≈ 10.4 µm, and the real FoV is ≈ 11.9 × 7.8 mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from controller.kinematics import distortion as lens
from controller.kinematics import dq

THETA_SAFE_DEG = 0.55  # the paper's θ_safe: half-angle of the FoV cone [deg]
THETA_SAFE_RAD = np.deg2rad(THETA_SAFE_DEG)
FOCUS_DISTANCE_M = 0.405  # camera -> tip distance in focus [m]
FOCUS_BAND_M = 0.005  # allowed |distance − FOCUS_DISTANCE_M| [m]


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics.

    Attributes:
        width, height: image size [px].
        fx, fy: focal length over pixel size, f/s_x and f/s_y [px].
        cx, cy: principal point [px] (image column, row).
        fov_width, fov_height: the centred "real FoV" rectangle [px] (undistorted coordinates).
        distortion: plumb-bob ``k1, k2, p1, p2, k3`` (5,) of the lens; all zero: a pinhole.
    """

    width: int = 1920
    height: int = 1080
    fx: float = 375.0 / np.tan(THETA_SAFE_RAD)
    fy: float = 375.0 / np.tan(THETA_SAFE_RAD)
    cx: float = 960.0
    cy: float = 540.0
    fov_width: int = 1150
    fov_height: int = 750
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("width", "height", "fx", "fy", "fov_width", "fov_height"):
            if not getattr(self, name) > 0:
                raise ValueError(f"Intrinsics.{name} must be > 0, got {getattr(self, name)}")
        d = tuple(float(x) for x in np.asarray(self.distortion, dtype=np.float64).ravel())
        if len(d) != 5 or not all(math.isfinite(x) for x in d):
            raise ValueError(f"Intrinsics.distortion must be 5 finite plumb-bob coefficients, got {self.distortion}")
        object.__setattr__(self, "distortion", d)

    @property
    def matrix(self) -> np.ndarray:
        """The camera matrix K (3, 3) [px]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def distorted(self) -> bool:
        """True when the lens has any non-zero distortion coefficient."""
        return lens.is_distorted(self.distortion)


DEFAULT_INTRINSICS = Intrinsics()


@dataclass(frozen=True)
class ViewLimits:
    """What the controller keeps of the camera's view: the FoV cone's half-angle ``theta_safe`` [rad] and
    the focus band, camera → tip distance ``focus_distance`` ± ``focus_band`` [m]. Default: the paper's
    (0.55°, 0.405 ± 0.005 m); a rig file's ``[camera]`` table gives its own
    (``CameraSpec.view``, :mod:`controller.rig.camera_view`)."""

    theta_safe: float = THETA_SAFE_RAD
    focus_distance: float = FOCUS_DISTANCE_M
    focus_band: float = FOCUS_BAND_M

    def __post_init__(self) -> None:
        if not 0 < self.theta_safe < math.pi / 2:
            raise ValueError(f"ViewLimits.theta_safe must lie in (0, π/2) rad, got {self.theta_safe}")
        if not 0 < self.focus_band < self.focus_distance:
            raise ValueError(f"ViewLimits.focus_band must lie in (0, focus_distance = {self.focus_distance}) m, "
                             f"got {self.focus_band}")

    @property
    def theta_safe_deg(self) -> float:
        """``theta_safe`` [deg] (the paper's exactly :data:`THETA_SAFE_DEG` when it is the paper's)."""
        return THETA_SAFE_DEG if self.theta_safe == THETA_SAFE_RAD else math.degrees(self.theta_safe)


DEFAULT_VIEW = ViewLimits()


def perturbed(K: Intrinsics, focal_error: float = 0.0, k1: float | None = None) -> Intrinsics:
    """``K`` with fx, fy × ``(1 + focal_error)`` and, when ``k1`` is given, the lens replaced by plumb-bob
    ``k1`` alone (k2 = p1 = p2 = k3 = 0): a true camera that differs from the nominal one."""
    s = 1.0 + focal_error
    lens_d = K.distortion if k1 is None else (k1, 0.0, 0.0, 0.0, 0.0)
    return replace(K, fx=K.fx * s, fy=K.fy * s, distortion=lens_d)


def distort_uv(uv: tuple[float, float] | None, K: Intrinsics = DEFAULT_INTRINSICS) -> tuple[float, float] | None:
    """Where the lens puts the centre-adjusted pinhole pixel ``uv`` [px]: its centre-adjusted image pixel
    (None stays None; unchanged without distortion)."""
    if uv is None or not K.distorted:
        return uv
    col, row = lens.distort_pixels([to_image(*uv, K)], K.matrix, K.distortion)[0]
    return from_image(float(col), float(row), K)


def undistort_uv(u: float, v: float, K: Intrinsics = DEFAULT_INTRINSICS) -> tuple[float, float]:
    """The centre-adjusted pinhole pixel [px] the lens maps to the measured centre-adjusted image pixel
    ``(u, v)`` [px] (``cv2.undistortPoints`` with ``P = K``; unchanged without distortion)."""
    if not K.distorted:
        return u, v
    col, row = lens.undistort_pixels([to_image(u, v, K)], K.matrix, K.distortion)[0]
    return from_image(float(col), float(row), K)


def pixel_to_line(u: float, v: float, K: Intrinsics = DEFAULT_INTRINSICS) -> np.ndarray:
    r"""Measured line direction ``y = l_oc(u, v)`` (paper eq. measured_line), camera frame.

    Args:
        u, v: centre-adjusted pixel as measured in the image [px]; ``K``'s lens distortion is removed
            first (:func:`undistort_uv`).
    Returns:
        Unit pure quaternion, shape (4,): ``(u s_x i + v s_y j − f k) / ‖·‖`` of the undistorted pixel.
    """
    u, v = undistort_uv(u, v, K)
    d = np.array([0.0, u / K.fx, v / K.fy, -1.0])
    return d / np.linalg.norm(d)


def project_camera(p_c, K: Intrinsics = DEFAULT_INTRINSICS) -> tuple[float, float] | None:
    """Centre-adjusted pixel of a point given in the camera frame [m]; None if not in front (−k side)."""
    p = np.asarray(p_c, dtype=np.float64)
    if p.shape == (4,):
        p = p[1:]
    if p.shape != (3,):
        raise ValueError(f"p_c must have shape (3,) or (4,), got {p.shape}")
    x, y, z = p.tolist()
    depth = -z
    if depth <= 1e-9:
        return None
    return K.fx * x / depth, K.fy * y / depth


def world_to_camera(x_cam, t_world) -> np.ndarray:
    """Point ``t_world`` ((3,) or pure (4,), metres) expressed in the camera frame of pose ``x_cam``; (3,)."""
    t = np.asarray(t_world, dtype=np.float64)
    if t.shape == (3,):
        t = np.concatenate([[0.0], t])
    if t.shape != (4,):
        raise ValueError(f"t_world must have shape (3,) or (4,), got {t.shape}")
    x = dq.dq(x_cam)
    return camera_point(dq.rotation_matrix(x[:4]), dq.translation(x)[1:], t[1:])


def project(x_cam, t_world, K: Intrinsics = DEFAULT_INTRINSICS) -> tuple[float, float] | None:
    """Centre-adjusted pixel of world point ``t_world`` seen by a camera at pose ``x_cam``."""
    return project_camera(world_to_camera(x_cam, t_world), K)


def to_image(u: float, v: float, K: Intrinsics = DEFAULT_INTRINSICS) -> tuple[float, float]:
    """Centre-adjusted (u, v) -> image (column, row) [px]."""
    return u + K.cx, v + K.cy


def from_image(col: float, row: float, K: Intrinsics = DEFAULT_INTRINSICS) -> tuple[float, float]:
    """Image (column, row) -> centre-adjusted (u, v) [px]."""
    return col - K.cx, row - K.cy


def in_real_fov(uv: tuple[float, float] | None, K: Intrinsics = DEFAULT_INTRINSICS) -> bool:
    """True when the centre-adjusted pixel lies inside the centred real-FoV rectangle."""
    if uv is None:
        return False
    u, v = uv
    return abs(u) <= K.fov_width / 2 and abs(v) <= K.fov_height / 2


def in_image(uv: tuple[float, float] | None, K: Intrinsics = DEFAULT_INTRINSICS) -> bool:
    """True when the centre-adjusted pixel lies inside the full image."""
    if uv is None:
        return False
    col, row = to_image(*uv, K)
    return 0 <= col < K.width and 0 <= row < K.height


def camera_point(R_cam, t_cam, p_world) -> np.ndarray:
    """Point (3,) [m] in the camera frame from the camera's rotation matrix and translation."""
    return np.asarray(R_cam).T @ (np.asarray(p_world, dtype=np.float64) - t_cam)


def project_points(x_cam, points_world, K: Intrinsics = DEFAULT_INTRINSICS) -> np.ndarray:
    """Centre-adjusted pixels (N, 2) [px] of world points (N, 3) [m] seen from the camera pose
    ``x_cam`` (8,), where they appear in the image: :func:`project` then, with a lens, :func:`distort_uv`
    (for overlays drawn on the camera image); NaN rows for points not in front of the camera."""
    x_cam = np.asarray(x_cam, dtype=np.float64)
    R = dq.rotation_matrix(dq.rotation(x_cam))
    t = dq.translation(x_cam)[1:]
    p_c = (np.asarray(points_world, dtype=np.float64).reshape(-1, 3) - t) @ R  # = R^T (p - t), row-wise
    depth = -p_c[:, 2]
    out = np.full((len(p_c), 2), np.nan)
    ok = depth > 1e-9
    out[ok, 0] = K.fx * p_c[ok, 0] / depth[ok]
    out[ok, 1] = K.fy * p_c[ok, 1] / depth[ok]
    if K.distorted and ok.any():
        c = np.array([K.cx, K.cy])
        out[ok] = lens.distort_pixels(out[ok] + c, K.matrix, K.distortion) - c
    return out


def angle_of(p_c) -> float:
    """Angle [rad] between the optical axis (−k) and the camera-frame point ``p_c`` (3,)."""
    x, y, z = np.asarray(p_c, dtype=np.float64).tolist()
    n = math.sqrt(x * x + y * y + z * z)
    return math.pi if n == 0 else math.acos(min(1.0, max(-1.0, -z / n)))


def angle_to_axis(x_cam, t_world) -> float:
    """Angle [rad] between the optical axis (−k) of ``x_cam`` and the line from its centre to ``t_world``."""
    return angle_of(world_to_camera(x_cam, t_world))
