"""The ``[camera]`` table's view limits: ``focus_distance_m``, ``focus_band_m`` and ``theta_safe_deg|_rad``,
read into a :class:`~controller.kinematics.camera.ViewLimits` (what the controller's FoV cone and focus band
keep). Light (no kinematics), so the console reads them with the rig loader's own rule and messages."""

from __future__ import annotations

import math

from controller.kinematics.camera import ViewLimits
from controller.rig.tables import Table

__all__ = ["read_view_limits"]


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
