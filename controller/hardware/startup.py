"""Start-up checks of the hardware mode: the robots' first joint states against the rig, before the loop runs.

Each check refuses with :class:`StartupError`, one line saying why (``fovcam controller`` exits 2
with it): no JointState on a branch within ``timeout_s`` (2 s); the JointState's joint names differ
from the rig's (the missing and the extra ones named); the joint count differs (names repeated, or
``position`` not one value per name); a position that is not finite or lies outside the rig's limits
(the joint, its value and the limit, in rad or m). The first joint states, in the rig's joint order,
are then the controller's q0. With a camera (:func:`check_first_image`): no image within
``CAMERA_TIMEOUT_S`` (5 s), an image that does not decode, or one whose size differs from the
intrinsics file's.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from controller.hardware.cdr import JointStateMsg

__all__ = ["StartupError", "check_capture_size", "check_first_image", "check_joint_state", "first_joint_states", "wait_for_states"]

START_TIMEOUT_S = 2.0
CAMERA_TIMEOUT_S = 5.0  # a camera driver may start after the robots' (and a rendering twin takes seconds)


class StartupError(RuntimeError):
    """The robots cannot be taken over: one line naming the key, the joint and the problem."""


def _unit(prismatic: bool) -> str:
    return "m" if prismatic else "rad"


def check_joint_state(key: str, msg: JointStateMsg, joints: Sequence[str], q_min: np.ndarray, q_max: np.ndarray,
                      prismatic: Sequence[bool] | None = None) -> np.ndarray:
    """The positions of ``msg`` (received on ``key``) in the order of ``joints`` (the rig's names),
    checked against the limits ``q_min``/``q_max`` (len(joints),) [rad or m; ``prismatic[i]``: m].

    Raises:
        StartupError: names missing or extra, a count that differs, a position outside its limits.
    """
    joints, names = list(joints), list(msg.name)
    prismatic = [False] * len(joints) if prismatic is None else list(prismatic)
    missing = [j for j in joints if j not in names]
    extra = sorted({n for n in names if n not in joints})
    if missing or extra:
        what = "; ".join(p for p in (f"missing {missing}" if missing else "", f"extra {extra}" if extra else "") if p)
        raise StartupError(f"{key}: the JointState's joint names differ from the rig's: {what}")
    if len(names) != len(joints):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise StartupError(f"{key}: the JointState has {len(names)} joint names, the rig {len(joints)} "
                           f"(repeated: {dup})")
    pos = np.asarray(msg.position, dtype=float)
    if pos.size != len(names):
        raise StartupError(f"{key}: the JointState has {pos.size} positions for {len(names)} joint names "
                           f"(the rig has {len(joints)} joints)")
    vel = np.asarray(msg.velocity, dtype=float)
    if vel.size not in (0, len(names)):
        raise StartupError(f"{key}: the JointState has {vel.size} velocities for {len(names)} joint names")
    idx = {n: i for i, n in enumerate(names)}
    q = pos[[idx[j] for j in joints]]
    for i, j in enumerate(joints):
        u, v = _unit(prismatic[i]), float(q[i])
        if not np.isfinite(v):
            raise StartupError(f"{key}: joint {j!r} = {v} is not a finite position")
        if v < q_min[i]:
            raise StartupError(f"{key}: joint {j!r} = {v:.6g} {u} is below its limit q_min = {q_min[i]:.6g} {u}")
        if v > q_max[i]:
            raise StartupError(f"{key}: joint {j!r} = {v:.6g} {u} is above its limit q_max = {q_max[i]:.6g} {u}")
    return q


def wait_for_states(latest: Callable[[], dict[str, JointStateMsg]], keys: dict[str, str],
                    timeout_s: float = START_TIMEOUT_S, poll_s: float = 0.005) -> dict[str, JointStateMsg]:
    """The first JointState of every branch (``keys``: branch name → its state key), polling
    ``latest()`` (branch name → newest message) for up to ``timeout_s`` [s].

    Raises:
        StartupError: a branch without a JointState after ``timeout_s``.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        got = latest()
        if all(b in got for b in keys):
            return {b: got[b] for b in keys}
        if time.monotonic() >= deadline:
            missing = [k for b, k in keys.items() if b not in got]
            raise StartupError(f"no JointState on {', '.join(missing)} within {timeout_s:g} s (is the robot's "
                               "zenoh-bridge-ros2dds up and joined with the bus's robot credentials?)")
        time.sleep(poll_s)


def first_joint_states(driver, q_min: np.ndarray, q_max: np.ndarray, prismatic: Sequence[bool],
                       timeout_s: float = START_TIMEOUT_S) -> np.ndarray:
    """q0 (n,) [rad, m]: every branch's first JointState from ``driver`` (a
    :class:`~controller.hardware.ros2.Ros2Driver`), checked (:func:`check_joint_state`) and
    concatenated in the branches' order; limits and ``prismatic`` (n,) over all branches."""
    msgs = wait_for_states(driver.latest_messages, {b.name: b.state_key for b in driver.branches}, timeout_s)
    out, i = [], 0
    for b in driver.branches:
        k = len(b.joints)
        out.append(check_joint_state(b.state_key, msgs[b.name], b.joints, q_min[i:i + k], q_max[i:i + k],
                                     prismatic[i:i + k]))
        i += k
    return np.concatenate(out)


def check_first_image(camera, size: tuple[int, int], intrinsics_file, timeout_s: float = CAMERA_TIMEOUT_S) -> None:
    """The first frame of ``camera`` (``wait_next(0, timeout)``, ``key``; an
    :class:`~controller.hardware.ros2_camera.EncodedFrame`) decodes to ``size`` = (width, height) [px],
    the size in ``intrinsics_file`` (named in the message).

    Raises:
        StartupError: no frame within ``timeout_s``, a frame that does not decode, another size.
    """
    import cv2

    f = camera.wait_next(0, timeout_s)
    if f is None:
        raise StartupError(f"no image on {camera.key} within {timeout_s:g} s (is the camera's driver up and its "
                           "zenoh-bridge-ros2dds joined with the bus's robot credentials?)")
    if f.kind in ("jpeg", "png"):
        img = cv2.imdecode(np.frombuffer(f.data, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise StartupError(f"{camera.key}: the first image ({f.kind}, {len(f.data)} bytes) does not decode")
        got = (img.shape[1], img.shape[0])
    else:
        got = (f.width, f.height)
    if got != tuple(size):
        raise StartupError(f"{camera.key}: the camera sends {got[0]}x{got[1]} images, the intrinsics file "
                           f"{intrinsics_file} is for {size[0]}x{size[1]}")


def check_capture_size(vision, device, size: tuple[int, int], intrinsics_file, timeout_s: float = CAMERA_TIMEOUT_S) -> None:
    """The first frame of an OpenCV capture (``vision.wait_first_size(timeout)``) has ``size`` =
    (width, height) [px], the size in ``intrinsics_file``.

    Raises:
        StartupError: no frame within ``timeout_s``, or another size.
    """
    got = vision.wait_first_size(timeout_s)
    if got is None:
        raise StartupError(f"no frame from the capture {device!r} within {timeout_s:g} s")
    if tuple(got) != tuple(size):
        raise StartupError(f"capture {device!r}: the camera sends {got[0]}x{got[1]} images, the intrinsics file "
                           f"{intrinsics_file} is for {size[0]}x{size[1]}")
