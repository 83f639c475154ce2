r"""One branch of a rig file (``[branches.drill]`` = R1, ``[branches.camera]`` = R2), read and checked.

A branch is ``base · prefix joints · mount · arm (a DQ Robotics robot JSON) · effector``:

- ``base``: world → first frame of the branch; ``effector``: arm flange → drill tip / camera optical
  frame. Each is ``{translation_m = [x, y, z], euler_xyz_deg|euler_xyz_rad = [α, β, γ]}``, the pose
  ``t · r_x(α) r_y(β) r_z(γ)`` of the parameter vector (intrinsic x-y'-z'' angles, *not* ROS's
  roll-pitch-yaw ``r_z r_y r_x``), or ``{dq = [w, x, y, z, w', x', y', z']}``, a unit dual quaternion.
- ``[[prefix]]``: standard DH rows before the arm (the paper's rotary stage and radial rail), each
  ``name``, ``type = "revolute"|"prismatic"``, ``theta_deg|_rad``, ``d_m``, ``a_m``, ``alpha_deg|_rad``
  and limits (revolute: ``q_min_deg|_rad``, ``q_max_deg|_rad``, ``qd_max_deg_s|_rad_s``; prismatic:
  ``q_min_m``, ``q_max_m``, ``qd_max_m_s``), velocity limits symmetric (±qd_max).
- ``mount``: the arm's base on the last prefix frame, ``Rz(yaw) Tz(z)`` (``yaw_deg|_rad``, ``z_m``).
  A rotation about and a shift along z commute with the arm's first DH row ``Rz(θ₁+q₁) Tz(d₁) …``, so
  they fold into it exactly: ``θ₁ += yaw``, ``d₁ += z`` (the paper's th_c and riser h_c). The arm
  file's ``reference_frame`` folds the same way and so must be a rotation about z and a shift along z
  when there is a prefix (identity for the shipped files).
- ``[[points]]``: collision points, ``frame`` (0-based frame index of the composed chain, or
  ``"effector"``), ``offset_m`` in that frame, ``checks`` ⊆ {"plane", "line"} (stage-top plane,
  stage-axis line), as :class:`~controller.kinematics.platform.Branch` has them.
- ``[prior]``: half-widths of the uniform prior error of each parameter kind
  (:data:`~controller.kinematics.platform.PARAMETER_KINDS`): ``base_translation_m``,
  ``base_rotation_deg|_rad``, ``dh_length_m``, ``dh_angle_deg|_rad``, ``effector_translation_m``,
  ``effector_rotation_deg|_rad``, and ``bound_scale`` (default 2): the adaptation bounds are
  nominal ± bound_scale × half-width.
- ``home_deg|_rad`` (optional): the arm's joint angles (one per arm joint, revolute arms only) from
  which the start-pose IK (``controller.control.scenario.initial_configuration``) begins; the prefix
  joints begin at 0. Default: the COBOTTA's HOME_POSE (the paper's).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controller.kinematics import dq
from controller.kinematics.chain import xyz_rpy_from_pose
from controller.kinematics.platform import PARAMETER_KINDS
from controller.rig.robot_json import RobotFileError, RobotModel, load_robot
from controller.rig.tables import Table

__all__ = ["BranchSpec", "CollisionPoint", "PrefixJoint", "Prior", "read_branch", "rz_tz",
           "JOINT_TYPES", "CHECKS", "UNIT_TOLERANCE"]

JOINT_TYPES = ("revolute", "prismatic")  # index = DHChain joint type (0, 1)
CHECKS = ("plane", "line")
UNIT_TOLERANCE = 1e-6  # largest |normalize(x) − x| coefficient accepted for a dq pose
_FOLD_TOLERANCE = 1e-12  # |x|, |y|, |α|, |β| of a reference_frame that folds into the first DH row
# prior keys in PARAMETER_KINDS order: (stem, is an angle)
_PRIOR = (("base_translation", False), ("base_rotation", True), ("dh_length", False), ("dh_angle", True),
          ("effector_translation", False), ("effector_rotation", True))
assert tuple(k for k, _ in _PRIOR) == PARAMETER_KINDS


@dataclass(frozen=True)
class PrefixJoint:
    """One DH row before the arm. θ, α [rad]; d, a [m]; limits [rad, rad/s] or [m, m/s] by type."""

    name: str
    joint_type: int  # 0 revolute, 1 prismatic
    theta: float
    d: float
    a: float
    alpha: float
    q_min: float
    q_max: float
    qd_max: float


@dataclass(frozen=True)
class CollisionPoint:
    """A collision point: ``frame`` (0-based, None = effector), ``offset`` (3,) [m] there, ``checks``."""

    frame: int | None
    offset: tuple[float, float, float]
    checks: tuple[str, ...]

    def as_platform_point(self) -> tuple:
        """The ``(frame, offset, checks)`` tuple of :class:`~controller.kinematics.platform.Branch`."""
        return (self.frame, self.offset, self.checks)


@dataclass(frozen=True)
class Prior:
    """Half-widths (6,) of the uniform prior error per PARAMETER_KINDS [m or rad], and the bound scale."""

    half_widths: np.ndarray
    bound_scale: float


@dataclass(frozen=True)
class BranchSpec:
    """One branch as the rig file describes it (all SI).

    Attributes:
        key: ``"drill"`` or ``"camera"``; name: ``"R1"`` or ``"R2"``.
        robot: the arm, from its DQ Robotics JSON file.
        prefix: DH rows before the arm.
        mount_yaw, mount_z: the arm's base on the last prefix frame, ``Rz(yaw) Tz(z)`` [rad, m].
        base, effector: ``(x, y, z, α, β, γ)`` [m, rad] of the rig file (before the arm file's frames).
        points: collision points.
        prior: prior parameter uncertainty.
        home: the arm's IK start angles (robot.n,) [rad], or None for the default.
    """

    key: str
    name: str
    robot: RobotModel
    prefix: tuple[PrefixJoint, ...]
    mount_yaw: float
    mount_z: float
    base: np.ndarray
    effector: np.ndarray
    points: tuple[CollisionPoint, ...]
    prior: Prior
    home: np.ndarray | None = None

    @property
    def n(self) -> int:
        """Joints of the composed chain (prefix + arm)."""
        return len(self.prefix) + self.robot.n


def rz_tz(pose6: np.ndarray) -> tuple[float, float] | None:
    """``(yaw, z)`` if the pose ``(x, y, z, α, β, γ)`` is ``Rz(yaw) Tz(z)`` (to 1e-12), else None."""
    x, y, z, al, be, ga = (float(v) for v in pose6)
    if max(abs(x), abs(y), abs(al), abs(be)) > _FOLD_TOLERANCE:
        return None
    return ga, z


def _pose(t: Table) -> np.ndarray:
    """A pose table -> ``(x, y, z, α, β, γ)`` [m, rad]."""
    if t.has("dq"):
        for other in ("translation_m", "euler_xyz_deg", "euler_xyz_rad"):
            if t.has(other):
                raise t.error(other, "give either dq or translation_m + euler_xyz_deg|_rad, not both")
        x = t.vector("dq", 8)
        if float(np.linalg.norm(x[:4])) == 0.0 or np.abs(dq.normalize(x) - x).max() > UNIT_TOLERANCE:
            n_p, dual = float(np.linalg.norm(x[:4])), float(np.dot(x[:4], x[4:]))
            raise t.error("dq", f"not a unit dual quaternion (|primary| = {n_p:.6g}, "
                                f"primary·dual = {dual:.3g}; tolerance {UNIT_TOLERANCE:g})")
        t.done()
        return xyz_rpy_from_pose(dq.normalize(x))
    xyz = t.vector("translation_m", 3)
    ang = t.angles("euler_xyz", 3)
    t.done()
    out = np.concatenate([xyz, ang])
    out.setflags(write=False)
    return out


def _prefix_joint(t: Table) -> PrefixJoint:
    name = t.string("name")
    jt = JOINT_TYPES.index(t.choice("type", JOINT_TYPES, "joint type"))
    theta, d, a, alpha = t.angle("theta"), t.number("d_m"), t.number("a_m"), t.angle("alpha")
    if jt == 0:
        q_min, q_max = t.angle("q_min"), t.angle("q_max")
        lo, hi = t.unit_key("q_min", ("rad", "deg")), t.unit_key("q_max", ("rad", "deg"))
        vkey = t.unit_key("qd_max", ("rad_s", "deg_s"))
        qd_max = t.number(vkey, positive=True)
        qd_max = float(np.deg2rad(qd_max)) if vkey.endswith("_deg_s") else qd_max
    else:
        q_min, q_max, qd_max = t.number("q_min_m"), t.number("q_max_m"), t.number("qd_max_m_s", positive=True)
        lo, hi = "q_min_m", "q_max_m"
    if q_max < q_min:
        raise t.error(hi, f"= {t.data[hi]!r} is below {lo} = {t.data[lo]!r}: limits inverted")
    t.done()
    return PrefixJoint(name, jt, theta, d, a, alpha, q_min, q_max, qd_max)


def _point(t: Table, n: int) -> CollisionPoint:
    frame = t.value("frame")
    if frame != "effector" and (isinstance(frame, bool) or not isinstance(frame, int) or not 0 <= frame < n):
        raise t.error("frame", f"= {frame!r}: expected a frame index 0..{n - 1} or \"effector\"")
    offset = tuple(float(v) for v in t.vector("offset_m", 3))
    checks = t.strings("checks", CHECKS)
    t.done()
    return CollisionPoint(None if frame == "effector" else frame, offset, checks)


def _prior(t: Table) -> Prior:
    half = [t.angle(stem, nonnegative=True) if is_angle else t.number(f"{stem}_m", nonnegative=True)
            for stem, is_angle in _PRIOR]
    scale = t.number("bound_scale", optional=True, default=2.0, positive=True)
    t.done()
    out = np.array(half)
    out.setflags(write=False)
    return Prior(out, scale)


def _robot(t: Table) -> RobotModel:
    path: Path = t.file("robot", must_exist=False)
    try:
        return load_robot(path)
    except RobotFileError as e:
        raise t.error("robot", str(e)) from None


def read_branch(t: Table, key: str, name: str) -> BranchSpec:
    """Read ``[branches.<key>]`` (see the module docstring); raises RigFileError naming the key path."""
    robot = _robot(t)
    prefix = tuple(_prefix_joint(p) for p in t.tables("prefix", optional=True))
    mount = t.table("mount", optional=True)
    yaw, z = 0.0, 0.0
    if mount is not None:
        yaw, z = mount.angle("yaw", optional=True, default=0.0), mount.number("z_m", optional=True, default=0.0)
        mount.done()
    if prefix and rz_tz(robot.parameters[:6]) is None:
        raise t.error("robot", f"{robot.path}: key 'reference_frame' must be a rotation about z and a shift "
                               "along z when prefix joints precede the arm (it folds into the first DH row)")
    base, effector = _pose(t.table("base")), _pose(t.table("effector"))
    n = len(prefix) + robot.n
    points = tuple(_point(p, n) for p in t.tables("points", optional=True))
    prior = _prior(t.table("prior"))
    home = t.angles("home", robot.n, optional=True)
    if home is not None and np.any(robot.chain.joint_types != 0):
        raise t.error(t.unit_key("home", ("rad", "deg")), f"{robot.path} has prismatic joints; home is for "
                                                          "revolute arms only")
    t.done()
    return BranchSpec(key, name, robot, prefix, yaw, z, base, effector, points, prior, home)
