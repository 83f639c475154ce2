r"""A lab's platform in one TOML file, ``rigs/<name>.toml``, read into a frozen, checked :class:`Rig`.

Sections (``docs/rig.md`` has the annotated example ``rigs/paper.toml``):

==========================  ===========================================================================
section                     keys
==========================  ===========================================================================
``[rig]``                   ``name``; ``description`` (optional)
``[branches.drill]`` (R1)   ``robot`` (a DQ Robotics robot JSON file), ``[[prefix]]`` DH rows, ``mount``,
``[branches.camera]`` (R2)  ``base``, ``effector``, ``[[points]]``, ``prior``: see :mod:`.branch`
``[camera]``                ``intrinsics`` (a ROS camera_info YAML, :mod:`.camera_info`), ``fov_width_px``,
                            ``fov_height_px``, ``focus_distance_m``, ``focus_band_m``,
                            ``theta_safe_deg|_rad``, ``tracker_weights`` (optional file),
                            ``[camera.source]``: ``kind`` and its keys, see :mod:`.camera_source`
``[stage]``                 ``radius_m`` (work-stage cylinder), ``top_z_m`` (its top plane, world z)
``[workspace]`` (optional)  the tip workspace cylinder: ``center_xy_m``, ``radius_m``, ``z_min_m``, ``z_max_m``;
                            the experiment's circle: ``circle_z_m`` (optional, default ``z_min_m`` + 0.02),
                            ``circle_radius_m`` (optional, default 0.04)
``[driver]``                ``kind`` (one of :data:`DRIVER_KINDS`); for ``ros2`` the joints and keys of
                            each branch, ``prefix``, ``stale_s``: see :mod:`.driver`
==========================  ===========================================================================

File paths are relative to the TOML file's directory (absolute ones are kept). Every key is
required unless marked optional; an unknown key is an error. Any problem raises
:class:`~controller.rig.tables.RigFileError` with one line ``<file>: <key path>: <what>``; errors of a
referenced file (robot JSON, camera_info) keep their own message behind the rig key path.

The controller's camera model (:class:`~controller.kinematics.camera.Intrinsics`) has plumb-bob
distortion and no skew, so the camera_info must be ``plumb_bob`` with ``K[0,1] = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from controller.kinematics.camera import ViewLimits
from controller.rig.branch import BranchSpec, read_branch
from controller.rig.camera_info import (
    CameraInfo,
    CameraInfoError,
    intrinsics_from_camera_info,
    load_camera_info,
)
from controller.rig.camera_source import CAMERA_SOURCE_KINDS, CameraSourceSpec, read_camera_source
from controller.rig.camera_view import read_view_limits
from controller.rig.driver import DRIVER_KINDS, DriverSpec, read_driver
from controller.rig.tables import RigFileError, Table, read_table
from controller.rig.work_area import StageSpec, WorkspaceSpec, read_stage, read_workspace

__all__ = ["CAMERA_SOURCE_KINDS", "DRIVER_KINDS", "BRANCH_KEYS", "CameraSpec", "DriverSpec", "Rig", "RigFileError",
           "StageSpec", "WorkspaceSpec", "load_rig"]

BRANCH_KEYS = {"drill": "R1", "camera": "R2"}


@dataclass(frozen=True)
class CameraSpec:
    """R2's camera: intrinsics, the real FoV, focus and θ_safe.

    Attributes:
        info: the camera_info file's contents.
        fov_width_px, fov_height_px: the centred "real FoV" rectangle [px].
        view: the FoV cone's half-angle θ_safe [rad] and the focus band, camera → tip distance in focus
            and the allowed deviation [m] (:class:`~controller.kinematics.camera.ViewLimits`: what the
            controller keeps).
        tracker_weights: the tip tracker's weights file, or None for the default.
        source: where images come from (:class:`~controller.rig.camera_source.CameraSourceSpec`).
    """

    info: CameraInfo
    fov_width_px: int
    fov_height_px: int
    view: ViewLimits
    tracker_weights: Path | None
    source: CameraSourceSpec

    @property
    def source_kind(self) -> str:
        """``"sim"``, ``"ros2"`` or ``"opencv"``."""
        return self.source.kind


@dataclass(frozen=True)
class Rig:
    """A rig file, read and checked (all SI).

    Attributes:
        path: the TOML file as given to :func:`load_rig`.
        name, description: from ``[rig]``.
        r1, r2: the drill and camera branches.
        camera: R2's camera.
        stage: the work stage.
        workspace: the tip workspace, or None when the file has no ``[workspace]``.
        driver_kind: the robot driver (``"sim"`` or ``"ros2"``).
        driver: the whole ``[driver]`` section (:class:`~controller.rig.driver.DriverSpec`).
    """

    path: Path
    name: str
    description: str
    r1: BranchSpec
    r2: BranchSpec
    camera: CameraSpec
    stage: StageSpec
    workspace: WorkspaceSpec | None
    driver_kind: str
    driver: DriverSpec | None = None

    @property
    def branches(self) -> tuple[BranchSpec, BranchSpec]:
        return (self.r1, self.r2)


def _camera_info(t: Table) -> CameraInfo:
    path = t.file("intrinsics", must_exist=False)
    try:
        info = load_camera_info(path)
    except CameraInfoError as e:
        raise t.error("intrinsics", str(e)) from None
    try:
        intrinsics_from_camera_info(info, 1, 1)  # skew and distortion model; the FoV is checked below
    except CameraInfoError as e:
        raise t.error("intrinsics", str(e)) from None
    return info


def _camera(t: Table) -> CameraSpec:
    info = _camera_info(t)
    w, h = t.integer("fov_width_px", positive=True), t.integer("fov_height_px", positive=True)
    for key, v, size in (("fov_width_px", w, info.width), ("fov_height_px", h, info.height)):
        if v > size:
            raise t.error(key, f"= {v} exceeds the image ({size} px in {info.path})")
    view = read_view_limits(t)
    weights = t.file("tracker_weights", optional=True)
    source = read_camera_source(t.table("source"))
    t.done()
    return CameraSpec(info, w, h, view, weights, source)


def load_rig(path) -> Rig:
    """Read and check a rig TOML file (see the module docstring and ``docs/rig.md``).

    Args:
        path: the file (str or Path); messages name it as given.

    Raises:
        RigFileError: one line naming the file, the key path and the problem.
    """
    path = Path(path)
    top = read_table(path, str(path))
    rig = top.table("rig")
    name, description = rig.string("name"), rig.string("description", optional=True, default="")
    rig.done()
    branches = top.table("branches")
    r1, r2 = (read_branch(branches.table(k), k, n) for k, n in BRANCH_KEYS.items())
    branches.done()
    camera = _camera(top.table("camera"))
    stage = read_stage(top.table("stage"))
    ws = top.table("workspace", optional=True)
    workspace = None if ws is None else read_workspace(ws)
    driver = read_driver(top.table("driver"), (r1, r2))
    top.done()
    return Rig(path, name, description, r1, r2, camera, stage, workspace, driver.kind, driver)
