"""The ``[camera]`` table's view limits: ``focus_distance_m``, ``focus_band_m`` and ``theta_safe_deg|_rad``,
read into a :class:`~controller.kinematics.camera.ViewLimits` (what the controller's FoV cone and focus band
keep), and :func:`read_camera_view`: a rig file's camera as the viewers draw it. Light (no kinematics), so
the console and the Foxglove bridge read it with the rig loader's own rules and messages."""

from __future__ import annotations

import math
from pathlib import Path

from controller.kinematics.camera import Intrinsics, ViewLimits
from controller.rig.camera_info import CameraInfoError, intrinsics_from_camera_info, load_camera_info
from controller.rig.tables import Table, read_table

__all__ = ["read_camera_view", "read_view_limits"]


def read_view_limits(t: Table) -> ViewLimits:
    """The view limits of the ``[camera]`` table ``t``; :class:`~controller.rig.tables.RigFileError` (one line
    naming the key) unless 0 < band < distance [m] and 0 < θ_safe < 90°."""
    dist = t.number("focus_distance_m", positive=True)
    band = t.number("focus_band_m", positive=True)
    if band >= dist:
        raise t.error("focus_band_m", f"= {band!r} must be below focus_distance_m = {dist!r}")
    theta = t.angle("theta_safe")
    if not 0 < theta < math.pi / 2:
        raise t.error(t.unit_key("theta_safe", ("rad", "deg")), "must lie in (0, 90°)")
    return ViewLimits(theta, dist, band)


def read_camera_view(path) -> tuple[Intrinsics, ViewLimits]:
    """The camera of the rig file ``path`` as a viewer draws it, ``(Intrinsics, ViewLimits)``: its camera_info's
    K, size and lens with the real FoV, θ_safe and the focus band. Only ``[camera]`` is read (the robots
    would bring in the kinematics); :class:`~controller.rig.tables.RigFileError` (one line) on a bad key or
    camera_info."""
    cam = read_table(Path(path), str(path)).table("camera")
    w, h = cam.integer("fov_width_px", positive=True), cam.integer("fov_height_px", positive=True)
    try:
        K = intrinsics_from_camera_info(load_camera_info(cam.file("intrinsics", must_exist=False)), w, h)
    except CameraInfoError as e:
        raise cam.error("intrinsics", str(e)) from None
    return K, read_view_limits(cam)
