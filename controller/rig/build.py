r"""What the controller uses, built from a :class:`~controller.rig.rig_file.Rig`: platform, intrinsics, bounds.

Each branch's chain is ``base · prefix rows · arm rows · effector`` (:mod:`.branch`):

- the mount ``Rz(yaw) Tz(z)`` and the arm file's ``reference_frame`` (when it is a rotation about z
  and a shift along z) fold into the arm's first DH row, ``θ₁ + yaw + γ_ref``, ``d₁ + z + z_ref``;
  otherwise (only allowed without a prefix) ``base · mount · reference_frame`` becomes the base;
- the arm file's ``effector`` precedes the rig's (flange → tool); when it is the identity, the rig's
  effector 6-vector is used as written, so no rounding enters.
- joint limits: the prefix rows' then the arm's; the velocity bound of an arm joint is
  ``min(−qd_min, qd_max)`` (the platform keeps one symmetric bound per joint).

With the paper's rig file every number comes out as :func:`~controller.kinematics.platform.make_platform`
computes it (see ``tests/rig/test_rig_file.py``).
"""

from __future__ import annotations

import numpy as np

from controller.kinematics import dq
from controller.kinematics.camera import Intrinsics
from controller.kinematics.chain import DHChain, pose_from_xyz_rpy, xyz_rpy_from_pose
from controller.kinematics.platform import (
    MISMATCH_PROFILES,
    Branch,
    Platform,
    draw_parameters,
    parameter_kinds,
)
from controller.rig.branch import BranchSpec, rz_tz
from controller.rig.camera_info import intrinsics_from_camera_info
from controller.rig.rig_file import Rig

__all__ = ["PROFILE_SCALES", "branch_from_spec", "intrinsics_from_rig", "make_platform_from_rig", "mismatch_from_rig",
           "parameter_bounds_from_rig", "prior_half_widths"]

#: a mismatch profile's scale of the rig's prior: ``MISMATCH_PROFILES`` has "small" = 0.5 × "typical"
PROFILE_SCALES = {"none": 0.0, "small": 0.5, "typical": 1.0}
assert set(PROFILE_SCALES) == set(MISMATCH_PROFILES)


def _readonly(v) -> np.ndarray:
    out = np.array(v, dtype=np.float64)
    out.setflags(write=False)
    return out


def branch_from_spec(spec: BranchSpec) -> Branch:
    """The :class:`~controller.kinematics.platform.Branch` of one rig branch (see the module docstring)."""
    arm, robot, k = spec.robot.chain, spec.robot, len(spec.prefix)
    theta = [j.theta for j in spec.prefix] + arm.theta.tolist()
    d = [j.d for j in spec.prefix] + arm.d.tolist()
    a = [j.a for j in spec.prefix] + arm.a.tolist()
    alpha = [j.alpha for j in spec.prefix] + arm.alpha.tolist()
    types = [j.joint_type for j in spec.prefix] + arm.joint_types.tolist()

    base = spec.base
    fold = rz_tz(robot.parameters[:6])
    if fold is not None:
        theta[k] = theta[k] + spec.mount_yaw + fold[0]
        d[k] = d[k] + spec.mount_z + fold[1]
    else:  # the loader allows this only without a prefix
        mount = pose_from_xyz_rpy((0.0, 0.0, spec.mount_z, 0.0, 0.0, spec.mount_yaw))
        base = xyz_rpy_from_pose(dq.mul(dq.mul(pose_from_xyz_rpy(base), mount), robot.reference_frame))

    effector = spec.effector
    if np.any(robot.parameters[-6:] != 0):
        effector = xyz_rpy_from_pose(dq.mul(robot.effector, pose_from_xyz_rpy(effector)))

    chain = DHChain(theta, d, a, alpha, types)
    a_nom = _readonly(chain.parameters(base=base, effector=effector))
    q_min = _readonly([j.q_min for j in spec.prefix] + robot.q_min.tolist())
    q_max = _readonly([j.q_max for j in spec.prefix] + robot.q_max.tolist())
    qd_max = _readonly([j.qd_max for j in spec.prefix] + np.minimum(-robot.qd_min, robot.qd_max).tolist())
    points = tuple(p.as_platform_point() for p in spec.points)
    return Branch(spec.name, chain, a_nom, q_min, q_max, qd_max, points)


def make_platform_from_rig(rig: Rig) -> Platform:
    """The :class:`~controller.kinematics.platform.Platform` the rig file describes."""
    return Platform(branch_from_spec(rig.r1), branch_from_spec(rig.r2),
                    stage_radius=rig.stage.radius_m, stage_top_z=rig.stage.top_z_m)


def intrinsics_from_rig(rig: Rig) -> Intrinsics:
    """The :class:`~controller.kinematics.camera.Intrinsics` of the rig's camera [px], its distortion included."""
    c = rig.camera
    return intrinsics_from_camera_info(c.info, c.fov_width_px, c.fov_height_px)


def prior_half_widths(rig: Rig, platform: Platform | None = None) -> np.ndarray:
    """The prior half-widths of every parameter, (6+4n₁+6 + 6+4n₂+6,) [m, rad]: each branch's ``[prior]``
    spread over its parameter vector by kind (``parameter_kinds``)."""
    platform = platform or make_platform_from_rig(rig)
    return np.concatenate([spec.prior.half_widths[parameter_kinds(branch.chain.n)]
                           for spec, branch in zip(rig.branches, platform.branches, strict=True)])


def mismatch_from_rig(seed: int, rig: Rig, profile: str = "typical", platform: Platform | None = None) -> np.ndarray:
    """"True" parameters drawn from the rig's prior: nominal + uniform errors of half-width
    ``PROFILE_SCALES[profile]`` × the prior [m, rad], the random stream of
    :func:`~controller.kinematics.platform.mismatch`. For ``rigs/paper.toml`` this equals
    ``mismatch(seed, profile)`` bit for bit (its prior is the "typical" profile)."""
    if profile not in PROFILE_SCALES:
        raise ValueError(f"profile must be one of {sorted(PROFILE_SCALES)}, got {profile!r}")
    platform = platform or make_platform_from_rig(rig)
    return draw_parameters(seed, platform, PROFILE_SCALES[profile] * prior_half_widths(rig, platform))


def parameter_bounds_from_rig(rig: Rig, platform: Platform | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Adaptation bounds ``(a_min, a_max)`` (2 × (6+4n+6),) = nominal ± bound_scale × the prior half-widths.

    The same expression as :func:`~controller.kinematics.platform.parameter_bounds` with the branch's
    own half-widths and scale (for ``rigs/paper.toml``: the "typical" profile, scale 2).
    """
    platform = platform or make_platform_from_rig(rig)
    lo, hi = [], []
    for spec, branch in zip(rig.branches, platform.branches, strict=True):
        half = spec.prior.half_widths[parameter_kinds(branch.chain.n)]
        lo.append(branch.a_nominal - spec.prior.bound_scale * half)
        hi.append(branch.a_nominal + spec.prior.bound_scale * half)
    return np.concatenate(lo), np.concatenate(hi)
