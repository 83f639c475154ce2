"""Wiring of the hardware mode: ``fovcam controller --rig FILE`` without ``--sim``.

The rig's ``[driver]`` must be ``kind = "ros2"``: a :class:`~controller.hardware.ros2.Ros2Driver`
on the controller's own Zenoh session (the bus's; the robot bridge joins it with the ``robot``
role, :mod:`controller.bus.rights`), one branch per rig branch with the rig's joint names and keys
and its ``stale_s``. The start-up checks (:mod:`controller.hardware.startup`) take the first joint
states within 2 s against the rig's names, count and limits; q0 is that state. The core runs on
the rig's nominal platform (``make_platform_from_rig``) with its prior and workspace, no simulator
truth (``a_true`` None), in ``kinematic`` mode: there is no camera or tracker yet (the rig's camera
source is ``sim`` only), so nothing could adapt.
"""

from __future__ import annotations

import numpy as np

from controller.control.trajectory import Workspace
from controller.hardware.ros2 import Branch, Ros2Driver
from controller.hardware.startup import START_TIMEOUT_S, first_joint_states
from controller.rig import Rig, make_platform_from_rig, parameter_bounds_from_rig, prior_half_widths
from controller.runtime.core import ControllerCore

__all__ = ["HardwareModeError", "hardware_stack", "robot_keys"]


class HardwareModeError(RuntimeError):
    """The settings or the rig do not describe a hardware set-up: one line."""


def _ros2(rig: Rig | None):
    if rig is None:
        raise HardwareModeError("hardware mode needs --rig FILE (env FOVCAM_RIG) with [driver] kind = \"ros2\"; "
                                "or run with --sim")
    if rig.driver is None or rig.driver.kind != "ros2":
        raise HardwareModeError(f"{rig.path}: driver.kind: = {rig.driver_kind!r}: the hardware mode needs "
                                "kind = \"ros2\" (or run with --sim)")
    return rig.driver


def robot_keys(rig: Rig | None) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``(joint-state keys, command keys)`` of the rig's ROS 2 driver: the robot role's rights."""
    d = _ros2(rig)
    return d.state_keys, d.command_keys


def hardware_stack(rig: Rig, session, timeout_s: float = START_TIMEOUT_S):
    """``(core, driver, None, None)`` on ``session``: the driver is closed again if a start-up check
    refuses (:class:`~controller.hardware.startup.StartupError`, one line)."""
    spec = _ros2(rig)
    branches = [Branch(b.name, b.joints, b.state_key, b.command_key) for b in spec.branches]
    P = make_platform_from_rig(rig)
    prismatic = np.concatenate([P.r1.chain.joint_types, P.r2.chain.joint_types]) == 1
    driver = Ros2Driver(session, branches, stale_s=spec.stale_s)
    try:
        q0 = first_joint_states(driver, P.q_min, P.q_max, prismatic, timeout_s)
    except BaseException:
        driver.close()
        raise
    a_min, a_max = parameter_bounds_from_rig(rig, P)
    w = rig.workspace
    ws = Workspace() if w is None else Workspace(w.center_xy_m, w.radius_m, w.z_min_m, w.z_max_m)
    core = ControllerCore(P, q0, None, mode="kinematic", workspace=ws, prior=(a_min, a_max, prior_half_widths(rig, P)))
    return core, driver, None, None
