r"""Hand-eye input from a recorded run: each camera frame paired with the camera robot's flange pose.

A run (``fovcam runs``, the console's Record button: :mod:`controller.runtime.recording`) holds the
camera's JPEG frames (``/camera/compressed``) and every tick's joint states (``/joint_states``, R1's
then R2's 8 joints). Each frame is paired with the joint state nearest its time stamp; R2's joints
through the nominal chain of the camera branch (:class:`~controller.kinematics.platform.Branch`, its
base included, up to the arm's last frame, no effector) give the flange pose in the world frame. A
frame is left out, with the reason, when

- ``no joint state within DT s``: no joint state within ``max_dt`` [s] of the frame;
- ``moving``: a camera-branch joint moves faster than ``max_speed`` [rad/s | m/s] at that state (the
  image and the pose would not belong together);
- ``same pose as NAME``: the robot has not moved (joints within ``min_joint_move`` [rad | m]) since a
  frame already kept, e.g. a still robot filmed at 30 Hz (hand-eye needs distinct motions).

Frames are named ``t=SECONDS``. Pure: the run is read by the caller (``fovcam calibrate handeye``,
:func:`controller.runtime.recording.read_run`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from controller.calibration.board import CalibrationError
from controller.calibration.detect import Rejection
from controller.kinematics import dq

__all__ = ["DEFAULT_MAX_DT_S", "DEFAULT_MAX_SPEED", "DEFAULT_MIN_JOINT_MOVE", "RunFrame", "flange_pose",
           "run_frames"]

DEFAULT_MAX_DT_S = 0.02
DEFAULT_MAX_SPEED = 1e-3  # rad/s | m/s
DEFAULT_MIN_JOINT_MOVE = 1e-4  # rad | m
CAMERA_JOINTS = slice(8, 16)  # R2 in the run's 16 joints


@dataclass(frozen=True)
class RunFrame:
    """A camera frame of a still robot: its name, grey image, R2's joints (8,) and the flange → world
    pose ``(R (3, 3), t (3,) [m])``."""

    name: str
    gray: np.ndarray
    q: np.ndarray
    flange: tuple[np.ndarray, np.ndarray]


def flange_pose(branch, q) -> tuple[np.ndarray, np.ndarray]:
    """Flange → world ``(R, t [m])`` of ``branch`` at joints ``q`` (8,): its nominal chain with the
    effector set to identity (base included)."""
    a = np.array(branch.a_nominal, dtype=np.float64)
    a[-6:] = 0.0
    x = branch.chain.fkm(np.asarray(q, dtype=np.float64), a)
    return dq.rotation_matrix(dq.rotation(x)), dq.vec3(dq.translation(x))


def run_frames(images, states, branch, max_dt: float = DEFAULT_MAX_DT_S, max_speed: float = DEFAULT_MAX_SPEED,
               min_joint_move: float = DEFAULT_MIN_JOINT_MOVE) -> tuple[list[RunFrame], list[Rejection]]:
    """The frames of a run a hand-eye calibration can use and those it cannot (module docstring).

    Args:
        images: ``(t [s], JPEG bytes)`` of each camera frame (``/camera/compressed``).
        states: ``(t [s], q (16,), q̇ (16,))`` of each joint state (``/joint_states``).
        branch: the camera branch (its nominal chain gives the flange).
    Raises:
        CalibrationError: no camera frames or no joint states, or a frame that does not decode.
    """
    if not images or not states:
        raise CalibrationError(f"--run: {len(images)} camera frame(s) and {len(states)} joint state(s); "
                               "hand-eye calibration needs both")
    states = sorted(states, key=lambda s: s[0])
    times = np.array([t for t, _, _ in states])
    kept: list[RunFrame] = []
    rejected: list[Rejection] = []
    for t, jpeg in sorted(images, key=lambda f: f[0]):
        name = f"t={t:.3f}"
        k = int(np.clip(np.searchsorted(times, t), 1, len(times) - 1)) if len(times) > 1 else 0
        k = k - 1 if k > 0 and abs(times[k - 1] - t) <= abs(times[k] - t) else k
        if abs(times[k] - t) > max_dt:
            rejected.append(Rejection(name, f"no joint state within {max_dt:g} s"))
            continue
        q = np.asarray(states[k][1], dtype=np.float64)[CAMERA_JOINTS]
        speed = float(np.max(np.abs(np.asarray(states[k][2], dtype=np.float64)[CAMERA_JOINTS])))
        if speed > max_speed:
            rejected.append(Rejection(name, f"moving (joint speed {speed:.3g} > {max_speed:g})"))
            continue
        same = next((f.name for f in kept if np.max(np.abs(f.q - q)) < min_joint_move), None)
        if same is not None:
            rejected.append(Rejection(name, f"same pose as {same}"))
            continue
        gray = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
        if gray is None:
            raise CalibrationError(f"--run: the camera frame at {name} does not decode")
        kept.append(RunFrame(name, gray, q, flange_pose(branch, q)))
    return kept, rejected
