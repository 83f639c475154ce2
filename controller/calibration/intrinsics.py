r"""Intrinsic calibration from board views (chessboard or ChArUco): ``cv2.calibrateCameraExtended`` and its figures.

The model is OpenCV's pinhole with plumb-bob distortion (``k1, k2, p1, p2, k3``). For a narrow field
(a microscope) some terms are not observable and are held instead: ``radial`` < 3 holds ``k3`` (and
``k2``) at 0, as ROS' ``camera_calibration`` holds ``k3`` by default; ``zero_tangent`` holds ``p1 = p2 = 0``;
``fix_principal_point`` keeps ``(cx, cy)`` at the image centre. The result is a ROS camera_info: ``K`` and ``D``
as calibrated, ``R = I`` (monocular) and ``P`` = ``cv2.getOptimalNewCameraMatrix(K, D, size, alpha=0)``
(the rectified image's matrix, as ``camera_calibration`` writes it).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from controller.calibration.board import CalibrationError, Chessboard
from controller.calibration.detect import View
from controller.rig.camera_info import CameraInfo, make_camera_info

__all__ = ["MIN_VIEWS", "IntrinsicCalibration", "calibrate_intrinsics", "calibration_flags"]

MIN_VIEWS = 3


@dataclass(frozen=True)
class IntrinsicCalibration:
    """An intrinsic calibration.

    Attributes:
        image_size: (width, height) [px].
        K: camera matrix (3, 3) [px].
        D: plumb-bob coefficients ``k1, k2, p1, p2, k3`` (5,).
        rms_px: RMS reprojection error over all corners [px] (``calibrateCamera``'s return value).
        view_errors_px: RMS reprojection error of each view (n_views,) [px].
        view_names: the views' names, in order.
        rvecs, tvecs: board poses in the camera frame (n_views, 3) [rad (Rodrigues), m].
        std_intrinsics: standard deviations of ``fx, fy, cx, cy, k1, k2, p1, p2, k3`` (9,) [px, 1].
    """

    image_size: tuple[int, int]
    K: np.ndarray
    D: np.ndarray
    rms_px: float
    view_errors_px: np.ndarray
    view_names: tuple[str, ...]
    rvecs: np.ndarray
    tvecs: np.ndarray
    std_intrinsics: np.ndarray

    def camera_info(self, camera_name: str) -> CameraInfo:
        """The calibration as a ROS camera_info (``R = I``, ``P`` of the rectified image, alpha 0)."""
        P, _ = cv2.getOptimalNewCameraMatrix(self.K, self.D, self.image_size, 0.0)
        return make_camera_info(camera_name, *self.image_size, self.K, self.D, "plumb_bob",
                                P=np.hstack([P, np.zeros((3, 1))]))


def calibration_flags(radial: int = 3, zero_tangent: bool = False, fix_principal_point: bool = False) -> int:
    """``cv2.calibrateCamera`` flags: ``radial`` (1..3) radial coefficients estimated, the others held at 0."""
    if radial not in (1, 2, 3):
        raise CalibrationError(f"--radial: must be 1, 2 or 3 coefficients, got {radial}")
    flags = {1: cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3, 2: cv2.CALIB_FIX_K3, 3: 0}[radial]
    if zero_tangent:
        flags |= cv2.CALIB_ZERO_TANGENT_DIST
    if fix_principal_point:
        flags |= cv2.CALIB_FIX_PRINCIPAL_POINT
    return flags


def calibrate_intrinsics(views: list[View], board: Chessboard | None, image_size: tuple[int, int],
                         flags: int = 0) -> IntrinsicCalibration:
    """Calibrate the camera from the kept views (at least :data:`MIN_VIEWS`).

    Args:
        views: detected boards (:func:`~controller.calibration.detect.select_views`).
        board: the chessboard (its square size sets the unit of ``tvecs``); None when every view
            carries its ``object_points`` (ChArUco).
        image_size: (width, height) [px].
        flags: ``cv2.calibrateCamera`` flags (:func:`calibration_flags`); 0: all of K and D free.
    Raises:
        CalibrationError: fewer than :data:`MIN_VIEWS` views.
    """
    if len(views) < MIN_VIEWS:
        raise CalibrationError(f"{len(views)} usable board view(s), calibration needs at least {MIN_VIEWS}")
    obj = [board.object_points() if v.object_points is None else v.object_points.astype(np.float32) for v in views]
    img = [v.corners.reshape(-1, 1, 2).astype(np.float32) for v in views]
    rms, K, D, rvecs, tvecs, std_in, _, per_view = cv2.calibrateCameraExtended(
        obj, img, tuple(image_size), None, None, flags=flags)
    return IntrinsicCalibration(
        image_size=(int(image_size[0]), int(image_size[1])), K=K, D=D.ravel()[:5], rms_px=float(rms),
        view_errors_px=np.asarray(per_view, dtype=np.float64).ravel(), view_names=tuple(v.name for v in views),
        rvecs=np.asarray(rvecs, dtype=np.float64).reshape(-1, 3),
        tvecs=np.asarray(tvecs, dtype=np.float64).reshape(-1, 3),
        std_intrinsics=np.asarray(std_in, dtype=np.float64).ravel()[:9])
