"""A rig file's work area: the ``[stage]`` cylinder and the optional ``[workspace]`` (the tip workspace and the
experiment's circle), read with one-line errors. Light (TOML only), so that the console checks uploads against
the rig's workspace with the rig loader's own rules (:func:`read_work_area`; the controller's objects:
``Workspace.from_rig`` and ``rig_circle`` in :mod:`controller.control.trajectory`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from controller.rig.tables import Table, read_table

__all__ = ["CIRCLE_ABOVE_FLOOR_M", "CIRCLE_RADIUS_M", "StageSpec", "WorkspaceSpec", "read_stage", "read_workspace",
           "read_work_area"]

CIRCLE_ABOVE_FLOOR_M = 0.02  # default circle height above the workspace floor (the paper's: 0.12 = 0.10 + 0.02)
CIRCLE_RADIUS_M = 0.04  # the paper's circle


@dataclass(frozen=True)
class StageSpec:
    """The work stage: a vertical cylinder of ``radius_m`` about the world z axis, top plane ``top_z_m`` [m]."""

    radius_m: float
    top_z_m: float


@dataclass(frozen=True)
class WorkspaceSpec:
    """The tip workspace, a vertical cylinder [m] (the numbers of ``controller.control.trajectory.Workspace``),
    and the experiment's tip circle: centre ``(*center_xy_m, circle_z_m)``, radius ``circle_radius_m`` [m]."""

    center_xy_m: tuple[float, float]
    radius_m: float
    z_min_m: float
    z_max_m: float
    circle_z_m: float
    circle_radius_m: float


def read_stage(t: Table) -> StageSpec:
    out = StageSpec(t.number("radius_m", positive=True), t.number("top_z_m"))
    t.done()
    return out


def read_workspace(t: Table) -> WorkspaceSpec:
    c = t.vector("center_xy_m", 2)
    r, lo, hi = t.number("radius_m", positive=True), t.number("z_min_m"), t.number("z_max_m")
    if hi <= lo:
        raise t.error("z_max_m", f"= {hi!r} must be above z_min_m = {lo!r}")
    cz = t.number("circle_z_m", optional=True, default=lo + CIRCLE_ABOVE_FLOOR_M)
    if not lo <= cz <= hi:
        raise t.error("circle_z_m", f"= {cz!r} is outside [z_min_m, z_max_m] = [{lo!r}, {hi!r}]")
    cr = t.number("circle_radius_m", optional=True, default=CIRCLE_RADIUS_M, positive=True)
    if cr > r:
        raise t.error("circle_radius_m", f"= {cr!r} exceeds the workspace radius_m = {r!r}")
    t.done()
    return WorkspaceSpec((float(c[0]), float(c[1])), r, lo, hi, cz, cr)


def read_work_area(path) -> tuple[StageSpec, WorkspaceSpec | None]:
    """The ``[stage]`` and ``[workspace]`` (None without one) of the rig file ``path``, nothing else read;
    :class:`~controller.rig.tables.RigFileError` (one line) on a bad key."""
    top = read_table(Path(path), str(path))
    ws = top.table("workspace", optional=True)
    return read_stage(top.table("stage")), None if ws is None else read_workspace(ws)
