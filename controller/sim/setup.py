"""A simulated session's set-up from a rig file, or the paper's platform: what SimWorld and the experiment share.

:func:`sim_setup` returns a :class:`SimSetup`: the nominal platform, the true parameters drawn from the
prior, the adaptation's prior (bounds and σ), the tip workspace, the experiment's circle and the IK start
of the start pose. Without a rig (``rig=None``) every number is today's: ``make_platform()``,
``mismatch(seed, profile)``, the "typical" profile's bounds (``prior=None``), ``Workspace()`` and the
paper's circle. With ``rigs/paper.toml`` the same numbers come out of the file (the platform bit for bit
but the COBOTTA velocity limits, within 1 ulp; ``tests/rig/test_rig_sim.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controller.control.adaptation_gains import AdaptationGains
from controller.control.scenario import COBOTTA_HOME
from controller.control.trajectory import CIRCLE_CENTER, Trajectory, Workspace, circle
from controller.kinematics.camera import DEFAULT_VIEW, ViewLimits
from controller.kinematics.platform import (
    MISMATCH_PROFILES,
    TIP_CIRCLE_PERIOD,
    TIP_CIRCLE_RADIUS,
    Platform,
    make_platform,
    mismatch,
    parameter_kinds,
)
from controller.rig import (
    Rig,
    RigFileError,
    load_rig,
    make_platform_from_rig,
    mismatch_from_rig,
    parameter_bounds_from_rig,
    prior_half_widths,
)

__all__ = ["SimSetup", "check_rig", "sim_setup", "resolve_rig"]


@dataclass(frozen=True)
class SimSetup:
    """One simulated session's platform and truth.

    Attributes:
        platform: the nominal platform (what the controller knows).
        a_true: the true parameters (88,) [m, rad].
        prior: the adaptation's ``(a_min, a_max, σ)`` (88,) each [m, rad], or None for the "typical" profile's.
        workspace: where tip targets are clamped.
        circle_center: the experiment circle's centre (3,) [m]; circle_radius: its radius [m].
        q_guess: the start-pose IK's start ``(q1, q2)`` (8,) each [rad, m].
        rig: the rig file, or None for the paper's built-in platform.
        view: the camera's FoV cone and focus band (the rig's ``[camera]``, or the paper's).
    """

    platform: Platform
    a_true: np.ndarray
    prior: tuple | None
    workspace: Workspace
    circle_center: tuple[float, float, float]
    circle_radius: float
    q_guess: tuple[np.ndarray, np.ndarray]
    rig: Rig | None = None
    view: ViewLimits = DEFAULT_VIEW

    def circle(self, duration: float | None = None) -> Trajectory:
        """The experiment's tip circle (period 30 s), ``duration`` [s] (default one period)."""
        return circle(radius=self.circle_radius, period=TIP_CIRCLE_PERIOD, center=self.circle_center,
                      duration=duration)


def resolve_rig(rig) -> Rig | None:
    """``rig`` as a :class:`Rig`: a loaded one, a path (loaded; RigFileError on a bad file) or None."""
    return load_rig(rig) if isinstance(rig, (str, Path)) else rig


def check_rig(path) -> Rig:
    """Load the rig file ``path`` and check that the simulation can use it (8 joints per branch).

    Raises:
        RigFileError (a ValueError): one line naming the file, key and problem.
    """
    rig = load_rig(path)
    _check_joints(rig)
    return rig


def _check_joints(rig: Rig) -> None:
    if rig.r1.n != 8 or rig.r2.n != 8:
        raise RigFileError(f"{rig.path}: branches: the controller needs 8 joints per branch (prefix + arm), "
                           f"got R1 {rig.r1.n}, R2 {rig.r2.n}")


def _guess(rig: Rig | None) -> tuple[np.ndarray, np.ndarray]:
    out = []
    for spec in ((None, None) if rig is None else rig.branches):
        home = COBOTTA_HOME if spec is None or spec.home is None else spec.home
        out.append(np.concatenate([np.zeros(8 - len(home)), home]))
    return out[0], out[1]


def _scaled(P: Platform, a, scale: float) -> np.ndarray:
    """Parameters (88,) whose offsets from ``P``'s nominal values are ``a``'s times ``scale``."""
    return P.a_nominal + scale * (a - P.a_nominal)


def sim_setup(seed: int = 0, profile: str = "typical", rig=None, scale: float = 1.0) -> SimSetup:
    """The set-up of seed ``seed``, mismatch ``profile`` (a ``MISMATCH_PROFILES`` name; with a rig, the
    scale of its prior, ``PROFILE_SCALES``) on ``rig`` (a :class:`Rig`, a rig file path, or None).

    ``scale`` (> 0) multiplies the true parameters' errors (the same draws, × ``scale``) and the
    adaptation's prior with them (bounds nominal ± bound_scale × scale × σ, and σ), as a lab whose
    robots are that much further off would widen its prior; 1 = the profile as it is.
    """
    if not (np.isfinite(scale) and 0 < scale <= 10):
        raise ValueError(f"mismatch scale must be in (0, 10], got {scale}")
    rig = resolve_rig(rig)
    if rig is None:
        P = make_platform()
        a_true, prior = mismatch(seed, profile, P), None
        if scale != 1.0:
            half = np.concatenate([np.asarray(MISMATCH_PROFILES["typical"][b.name])[parameter_kinds()]
                                   for b in P.branches])
            a_true = _scaled(P, a_true, scale)
            bound = AdaptationGains().bounds_scale * scale * half
            prior = (P.a_nominal - bound, P.a_nominal + bound, scale * half)
        return SimSetup(P, a_true, prior, Workspace(), CIRCLE_CENTER, TIP_CIRCLE_RADIUS, _guess(None))
    _check_joints(rig)
    P = make_platform_from_rig(rig)
    a_min, a_max = parameter_bounds_from_rig(rig, P)
    a_true = _scaled(P, mismatch_from_rig(seed, rig, profile, P), scale)
    a_min, a_max = _scaled(P, a_min, scale), _scaled(P, a_max, scale)
    w = rig.workspace
    if w is None:
        ws, center, radius = Workspace(), CIRCLE_CENTER, TIP_CIRCLE_RADIUS
    else:
        ws = Workspace.from_rig(w)
        center, radius = (w.center_xy_m[0], w.center_xy_m[1], w.circle_z_m), w.circle_radius_m
    return SimSetup(P, a_true, (a_min, a_max, scale * prior_half_widths(rig, P)), ws, center, radius,
                    _guess(rig), rig, rig.camera.view)
