"""Wiring of the hardware mode: ``fovcam controller --rig FILE`` without ``--sim``.

The rig's ``[driver]`` must be ``kind = "ros2"``: a :class:`~controller.hardware.ros2.Ros2Driver`
on the controller's own Zenoh session (the bus's; the robot bridge joins it with the ``robot``
role, :mod:`controller.bus.rights`), one branch per rig branch with the rig's joint names and keys
and its ``stale_s``. The start-up checks (:mod:`controller.hardware.startup`) take the first joint
states within 2 s against the rig's names, count and limits; q0 is that state. With
``[camera.source] kind = "ros2"`` the camera's image topic comes in on the same session
(:class:`~controller.hardware.ros2_camera.Ros2Camera`; its key is one of the robot role's), its first
image must arrive within 5 s at the intrinsics file's size, and the vision child process
(:class:`~controller.tracker.process.TrackerProcess`) decodes and tracks every frame with the rig's
tracker weights. With ``kind = "opencv"`` the vision child opens the capture itself (device, URL,
video file or GStreamer pipeline) and its first frame must come within 5 s at the intrinsics' size. The core runs on the rig's nominal platform (``make_platform_from_rig``) with its
prior and workspace, no simulator truth (``a_true`` None), in ``kinematic`` mode until a client
switches it (adaptive needs the camera; without one nothing could adapt).
"""

from __future__ import annotations

import time

import numpy as np

from controller.control.trajectory import Workspace
from controller.hardware.ros2 import Branch, Ros2Driver
from controller.hardware.startup import (
    START_TIMEOUT_S,
    StartupError,
    check_capture_size,
    check_first_image,
    first_joint_states,
)
from controller.rig import (
    Rig,
    intrinsics_from_rig,
    make_platform_from_rig,
    parameter_bounds_from_rig,
    prior_half_widths,
)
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
    """``(keys the robot side publishes, command keys)`` of the rig's ROS 2 driver and camera: the
    robot role's rights (joint states, and the image topic when ``[camera.source]`` is ros2)."""
    d = _ros2(rig)
    src = rig.camera.source
    return d.state_keys + ((src.key,) if src.kind == "ros2" else ()), d.command_keys


def _vision(rig: Rig, session):
    """``(tracker source, camera feed)`` of the rig's camera (the feed's ``close`` ends both); ``(None, None)``
    with a ``sim`` camera source."""
    from controller.tracker.process import TrackerProcess

    src, K = rig.camera.source, intrinsics_from_rig(rig)
    if src.kind == "ros2":
        from controller.hardware.ros2_camera import Ros2Camera

        cam = Ros2Camera(session, src.key, src.compressed)
        try:
            check_first_image(cam, (K.width, K.height), rig.camera.info.path)
        except BaseException:
            cam.close()
            raise
        vision = TrackerProcess(cam, K, weights=rig.camera.tracker_weights)
    elif src.kind == "opencv":
        vision = TrackerProcess(None, K, weights=rig.camera.tracker_weights, capture=(src.device, src.api))
    else:
        return None, None
    try:
        if not vision.wait_ready():
            time.sleep(0.3)  # the child's last word, if it had one
            raise StartupError(vision.results.failure or "the vision process (U-Net tracker) did not start within 120 s")
        if src.kind == "opencv":
            check_capture_size(vision, src.device, (K.width, K.height), rig.camera.info.path)
    except BaseException:
        vision.close()
        raise
    return vision.tracker(), vision


def hardware_stack(rig: Rig, session, timeout_s: float = START_TIMEOUT_S):
    """``(core, driver, tracker, camera)`` on ``session`` (tracker and camera None without a ros2 camera
    source); the driver is closed again if a start-up check refuses
    (:class:`~controller.hardware.startup.StartupError`, one line)."""
    spec = _ros2(rig)
    branches = [Branch(b.name, b.joints, b.state_key, b.command_key) for b in spec.branches]
    P = make_platform_from_rig(rig)
    prismatic = np.concatenate([P.r1.chain.joint_types, P.r2.chain.joint_types]) == 1
    driver = Ros2Driver(session, branches, stale_s=spec.stale_s)
    try:
        q0 = first_joint_states(driver, P.q_min, P.q_max, prismatic, timeout_s)
        tracker, camera = _vision(rig, session)
    except BaseException:
        driver.close()
        raise
    a_min, a_max = parameter_bounds_from_rig(rig, P)
    ws = Workspace.from_rig(rig.workspace)  # the paper's without a [workspace]
    core = ControllerCore(P, q0, None, mode="kinematic", workspace=ws, prior=(a_min, a_max, prior_half_widths(rig, P)),
                          view=rig.camera.view)  # the rig camera's FoV cone and focus band
    core.ctrl.K = intrinsics_from_rig(rig)  # the measured line through the rig's camera (its lens undistorted)
    return core, driver, tracker, camera
