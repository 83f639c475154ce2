r"""The platform of the paper: two 8-DoF branches around a central work stage.

Each branch is ``stage rotation (R) → radial linear actuator (P) → Denso COBOTTA (6R)``
(paper, "Problem statement"). R1 holds the micro drill (effector = drill tip, +k along the bit
toward the tip); R2 holds the microscope camera (effector = optical frame, optical axis −k).

World frame: origin on the table at the work-stage axis, z up. Numbers and where they come from:

=============================  =============  ======================================================
quantity                       value          source / reason
=============================  =============  ======================================================
COBOTTA DH (6 joints)          see COBOTTA_*  standard DH derived from DENSO's URDF (denso_cobotta_ros),
                                              matches URDF FK to 1.8e-15; q_DH = q_URDF
COBOTTA limits                 see below      ``denso_cobotta_ros`` joint_limits.yaml (collab speeds)
stage cylinder radius          0.05 m         a 10 cm mouse / egg holder; must stay clear of the
                                              4 cm drill circle's tool shafts
stage top plane                z = 0.10 m     table to specimen holder top
drill-tip circle               r = 0.04 m,    the paper's trajectory, 2 cm above the holder top
                               z = 0.12 m     (skull / egg-shell surface height)
rail height (stage joint d)    0.0 m          rails on the table
R1 radial offset d0            0.30 m         puts the drill tip on the circle with the COBOTTA
                                              near DENSO's HOME_POSE (flange 0.23 m ahead)
R1 COBOTTA riser h_c           0.00 m         COBOTTA base on the carriage
R2 radial offset d0            0.60 m         camera 0.405 m from the tip, looking down ≈ 40°
R2 COBOTTA riser h_c           0.24 m         lifts the camera arm so the view line clears R1
COBOTTA yaw on carriage th_c   −π/2           COBOTTA x (forward) faces the stage centre
drill tip offset               0.09 m on +k   MD1200 hand-piece + bit length beyond the flange
camera optical centre offset   0.075 m on +k  camera body + VS-LDA75 lens; frame turned π about x
                                              so −k (optical axis) = flange +k
stage joint limits             ±π rad,        rotary stage; slow on purpose (payload inertia)
                               0.10 rad/s
radial actuator limits         ±0.10 m,       linear rail stroke around d0
                               0.02 m/s
=============================  =============  ======================================================
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from controller.kinematics.chain import DHChain
from controller.kinematics.stage import STAGE_RADIUS, STAGE_TOP_Z

__all__ = [
    "Branch", "Platform", "PARAMETER_KINDS", "MISMATCH_PROFILES", "make_platform", "mismatch",
    "parameter_kinds", "parameter_bounds", "draw_parameters",
]

# COBOTTA (CVR038) standard DH, derived from DENSO's URDF (denso_cobotta_ros); q_DH = q_URDF
COBOTTA_THETA = [0.0, -np.pi / 2, -np.pi / 2, 0.0, np.pi, 0.0]
COBOTTA_D = [0.18, 0.0, 0.02, 0.1775, -0.0645, 0.042]
COBOTTA_A = [0.0, 0.165, 0.012, 0.0, 0.0, 0.0]
COBOTTA_ALPHA = [-np.pi / 2, 0.0, -np.pi / 2, np.pi / 2, np.pi / 2, 0.0]
COBOTTA_Q_MIN = np.deg2rad([-150.0, -60.0, 18.0, -170.0, -95.0, -170.0])
COBOTTA_Q_MAX = np.deg2rad([150.0, 100.0, 140.0, 170.0, 135.0, 170.0])
COBOTTA_Q_DOT_MAX = np.array([0.4032, 0.3922, 0.7257, 0.7391, 0.7391, 1.1093])  # rad/s

TIP_CIRCLE_RADIUS = 0.04  # m
TIP_CIRCLE_Z = 0.12  # m
TIP_CIRCLE_PERIOD = 30.0  # s


@dataclass(frozen=True)
class Branch:
    """One 8-DoF branch: its chain, nominal parameters (44,), limits, collision points.

    Attributes:
        name: "R1" or "R2".
        chain: the DH chain (8 joints).
        a_nominal: nominal parameter vector (6 + 32 + 6,).
        q_min, q_max: joint position limits (8,) [rad, m].
        q_dot_max: joint velocity limits (8,) [rad/s, m/s] (symmetric).
        points: collision points as (frame index or None for the effector, offset (3,) in that
            frame [m], checks "plane" and/or "line").
    """

    name: str
    chain: DHChain
    a_nominal: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    q_dot_max: np.ndarray
    points: tuple = field(default=())


def _branch(name: str, yaw: float, d0: float, h_c: float, effector: tuple, points: tuple) -> Branch:
    theta = [0.0, 0.0, -np.pi / 2 + COBOTTA_THETA[0], *COBOTTA_THETA[1:]]
    d = [0.0, d0, COBOTTA_D[0] + h_c, *COBOTTA_D[1:]]
    a = [0.0, 0.0, *COBOTTA_A]
    alpha = [-np.pi / 2, np.pi / 2, *COBOTTA_ALPHA]
    chain = DHChain(theta, d, a, alpha, [0, 1, 0, 0, 0, 0, 0, 0])
    a_nom = chain.parameters(base=(0, 0, 0, 0, 0, yaw), effector=effector)
    a_nom.setflags(write=False)
    q_min = np.concatenate([[-np.pi, -0.10], COBOTTA_Q_MIN])
    q_max = np.concatenate([[np.pi, 0.10], COBOTTA_Q_MAX])
    q_dot_max = np.concatenate([[0.10, 0.02], COBOTTA_Q_DOT_MAX])
    return Branch(name, chain, a_nom, q_min, q_max, q_dot_max, points)


@dataclass(frozen=True)
class Platform:
    """Both branches and the work stage. ``q = [q1; q2]`` (16,), ``a = [a1; a2]`` (88,)."""

    r1: Branch
    r2: Branch
    stage_radius: float = STAGE_RADIUS
    stage_top_z: float = STAGE_TOP_Z

    @property
    def branches(self) -> tuple[Branch, Branch]:
        return (self.r1, self.r2)

    # the joined (16,) / (88,) arrays, made once (read-only: a tick reads them, never writes them)
    @cached_property
    def a_nominal(self) -> np.ndarray:
        return _read_only(np.concatenate([self.r1.a_nominal, self.r2.a_nominal]))

    @cached_property
    def q_min(self) -> np.ndarray:
        return _read_only(np.concatenate([self.r1.q_min, self.r2.q_min]))

    @cached_property
    def q_max(self) -> np.ndarray:
        return _read_only(np.concatenate([self.r1.q_max, self.r2.q_max]))

    @cached_property
    def q_dot_max(self) -> np.ndarray:
        return _read_only(np.concatenate([self.r1.q_dot_max, self.r2.q_dot_max]))


def _read_only(x: np.ndarray) -> np.ndarray:
    x.setflags(write=False)
    return x


def make_platform() -> Platform:
    """The nominal platform (see the module docstring for every number)."""
    # collision points: (frame index 0..7 or None = effector, offset in that frame, checks)
    # frame 2 = COBOTTA base (below the stage top: cylinder only), 3 = shoulder after J2
    # (plane and cylinder), 7 = flange, effector points (above the stage: plane only).
    r1_points = (
        (2, (0.0, 0.0, 0.0), ("line",)),
        (3, (0.0, 0.0, 0.0), ("plane", "line")),
        (7, (0.0, 0.0, 0.0), ("plane",)),
        (None, (0.0, 0.0, -0.03), ("plane",)),  # drill bit, 3 cm above the tip
    )
    r2_points = (
        (2, (0.0, 0.0, 0.0), ("line",)),
        (3, (0.0, 0.0, 0.0), ("plane", "line")),
        (7, (0.0, 0.0, 0.0), ("plane",)),
        (None, (0.0, 0.0, 0.0), ("plane",)),  # lens front / optical centre
    )
    r1 = _branch("R1", 0.0, 0.30, 0.0, (0, 0, 0.09, 0, 0, 0), r1_points)
    r2 = _branch("R2", np.pi, 0.60, 0.24, (0, 0, 0.075, np.pi, 0, 0), r2_points)
    return Platform(r1, r2)


# -- parameter kinds, bounds and mismatch profiles ----------------------------------------------
PARAMETER_KINDS = ("base_translation", "base_rotation", "dh_length", "dh_angle", "effector_translation",
                   "effector_rotation")


def parameter_kinds(n_joints: int = 8) -> np.ndarray:
    """Kind (index into PARAMETER_KINDS) of each entry of one branch's parameter vector."""
    kinds = [0, 0, 0, 1, 1, 1]
    for _ in range(n_joints):
        kinds += [3, 2, 2, 3]  # θ angle, d length, a length, α angle
    kinds += [4, 4, 4, 5, 5, 5]
    return np.array(kinds)


# half-widths of the uniform errors, per kind: (base t [m], base r [rad], DH length [m],
# DH angle [rad], effector t [m], effector r [rad]); R2's effector = camera extrinsics.
MISMATCH_PROFILES: dict[str, dict[str, tuple]] = {
    "none": {"R1": (0, 0, 0, 0, 0, 0), "R2": (0, 0, 0, 0, 0, 0)},
    # typical: DH lengths ~±0.5 mm, angles ~±0.2°, base ~±2 mm/±0.3°, camera ~±2 mm/±1°,
    # drill-tip calibration ~±0.5 mm/±0.2° (ISSUE #2 error profile)
    "typical": {
        "R1": (2e-3, np.deg2rad(0.3), 0.5e-3, np.deg2rad(0.2), 0.5e-3, np.deg2rad(0.2)),
        "R2": (2e-3, np.deg2rad(0.3), 0.5e-3, np.deg2rad(0.2), 2e-3, np.deg2rad(1.0)),
    },
}
MISMATCH_PROFILES["small"] = {
    k: tuple(0.5 * np.asarray(v)) for k, v in MISMATCH_PROFILES["typical"].items()
}


def parameter_bounds(platform: Platform, scale: float = 2.0, profile: str = "typical") -> tuple:
    """Adaptation bounds (a_min, a_max) (88,) = nominal ± ``scale`` × the profile's half-widths."""
    if profile not in MISMATCH_PROFILES or profile == "none":
        raise ValueError(f"profile must be one of {sorted(set(MISMATCH_PROFILES) - {'none'})}, got {profile!r}")
    kinds = parameter_kinds()
    half = np.concatenate([np.asarray(MISMATCH_PROFILES[profile][b.name])[kinds] for b in platform.branches])
    a0 = platform.a_nominal
    return a0 - scale * half, a0 + scale * half


def draw_parameters(seed: int, platform: Platform, half_widths) -> np.ndarray:
    """Nominal + uniform errors in ``[−half, +half]`` per entry, ``half_widths`` (88,) [m, rad]; the
    random stream of :func:`mismatch` (one ``default_rng(seed)``, R1's 44 draws then R2's)."""
    half_widths = np.asarray(half_widths, dtype=np.float64)
    rng = np.random.default_rng(seed)
    out, i = [], 0
    for b in platform.branches:
        half = half_widths[i:i + b.a_nominal.size]
        i += b.a_nominal.size
        out.append(b.a_nominal + rng.uniform(-1.0, 1.0, half.size) * half)
    return np.concatenate(out)


def mismatch(seed: int, profile: str = "typical", platform: Platform | None = None) -> np.ndarray:
    """"True" parameters (88,) = nominal + uniform errors of ``profile`` (reproducible per seed)."""
    if profile not in MISMATCH_PROFILES:
        raise ValueError(f"profile must be one of {sorted(MISMATCH_PROFILES)}, got {profile!r}")
    platform = platform or make_platform()
    kinds = parameter_kinds()
    half = np.concatenate([np.asarray(MISMATCH_PROFILES[profile][b.name], dtype=np.float64)[kinds]
                           for b in platform.branches])
    return draw_parameters(seed, platform, half)
