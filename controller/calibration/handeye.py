r"""Hand-eye calibration: the camera's pose on the flange from board views at several robot poses.

Each view gives the board's pose in the camera (``cv2.solvePnP`` on the detected corners with the
camera's K and plumb-bob D) and the robot gives the flange's pose in its base; the board is fixed in
the base frame, so ``G_i X B_i`` is the same for every view (G: flange → base, X: camera → flange,
B: board → camera). ``cv2.calibrateHandEye`` solves for X by :data:`METHODS` (Tsai, Park,
Daniilidis). The consistency figure of a solution is the spread of the board's pose in the base
over the views (position [m], rotation [rad] from their mean).

Camera frames here are OpenCV's (x right, y down, optical axis +z). The rig's camera effector is the
optical frame with the axis along −k: :func:`rig_effector` turns X by 180° about x (OpenCV's z to −k).
fovcam's image model puts ``v`` along the image row with the axis along −k (see
``controller/kinematics/camera.py``), a mirror of OpenCV's; the 180° turn keeps u and the axis and
flips the sign of v, so check the sign of v on a rig before using the result as its nominal value.
"""

from __future__ import annotations

import cv2
import numpy as np

from controller.calibration.board import CalibrationError, Chessboard
from controller.calibration.detect import View

__all__ = ["METHODS", "OPENCV_TO_RIG", "board_in_camera", "board_spread", "calibrate_hand_eye", "rig_effector"]

METHODS = {"Tsai": cv2.CALIB_HAND_EYE_TSAI, "Park": cv2.CALIB_HAND_EYE_PARK,
           "Daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS}
OPENCV_TO_RIG = np.diag([1.0, -1.0, -1.0])  # 180° about x: OpenCV's optical axis +z -> the rig's -k
MIN_POSES = 3


def board_in_camera(views: list[View], board: Chessboard, K, D) -> list[tuple[np.ndarray, np.ndarray]]:
    """Board → camera ``(R (3, 3), t (3,) [m])`` of each view by ``cv2.solvePnP`` (iterative)."""
    out = []
    obj = board.object_points().astype(np.float64)
    for v in views:
        ok, rvec, tvec = cv2.solvePnP(obj, v.corners.astype(np.float64), np.asarray(K, dtype=np.float64),
                                      np.asarray(D, dtype=np.float64))
        if not ok:
            raise CalibrationError(f"{v.name}: cv2.solvePnP found no board pose")
        out.append((cv2.Rodrigues(rvec)[0], tvec.ravel()))
    return out


def calibrate_hand_eye(flange_in_base, board_in_cam) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Camera → flange ``(R (3, 3), t (3,) [m])`` by each of :data:`METHODS`.

    Args:
        flange_in_base: per view, flange → base ``(R, t [m])``.
        board_in_cam: per view, board → camera ``(R, t [m])``, same order.
    Raises:
        CalibrationError: fewer than 3 views.
    """
    if len(flange_in_base) < MIN_POSES or len(flange_in_base) != len(board_in_cam):
        raise CalibrationError(f"{min(len(flange_in_base), len(board_in_cam))} robot pose(s) with a board view, "
                               f"hand-eye calibration needs at least {MIN_POSES}")
    Rg, tg = [np.asarray(r) for r, _ in flange_in_base], [np.asarray(t).reshape(3, 1) for _, t in flange_in_base]
    Rb, tb = [np.asarray(r) for r, _ in board_in_cam], [np.asarray(t).reshape(3, 1) for _, t in board_in_cam]
    out = {}
    for name, method in METHODS.items():
        R, t = cv2.calibrateHandEye(Rg, tg, Rb, tb, method=method)
        out[name] = (R, t.ravel())
    return out


def board_spread(flange_in_base, board_in_cam, X) -> tuple[float, float]:
    """Largest distance [m] and angle [rad] of the board's pose in the base, ``G_i X B_i``, from their
    mean over the views: 0 for a perfect X."""
    Rx, tx = X
    poses = [(Rg @ Rx @ Rb, Rg @ (Rx @ tb + tx) + tg) for (Rg, tg), (Rb, tb) in zip(flange_in_base, board_in_cam,
                                                                                       strict=True)]
    t_mean = np.mean([t for _, t in poses], axis=0)
    U, _, Vt = np.linalg.svd(np.sum([R for R, _ in poses], axis=0))
    R_mean = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    dist = max(float(np.linalg.norm(t - t_mean)) for _, t in poses)
    ang = max(float(np.linalg.norm(cv2.Rodrigues(R_mean.T @ R)[0])) for R, _ in poses)
    return dist, ang


def rig_effector(X) -> tuple[np.ndarray, np.ndarray]:
    """The rig's camera effector ``(translation (3,) [m], euler_xyz (3,) [deg])`` (``t · r_x r_y r_z``, as
    rig files write it) of the OpenCV camera → flange transform ``X``, turned by :data:`OPENCV_TO_RIG`."""
    from controller.kinematics import dq
    from controller.kinematics.chain import xyz_rpy_from_pose

    R, t = X
    pose = dq.from_rt(dq.from_rotation_matrix(R @ OPENCV_TO_RIG), np.asarray(t, dtype=np.float64))
    v = xyz_rpy_from_pose(pose)
    return v[:3], np.rad2deg(v[3:])
