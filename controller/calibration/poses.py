"""Robot poses for hand-eye calibration: a CSV file, one row per board image.

Columns (a header row with exactly these names, any order): ``image`` (a file name, relative to the
CSV's folder or absolute), ``x_m, y_m, z_m`` (the flange's position in the arm's base frame [m]) and
``qw, qx, qy, qz`` (its orientation, a unit quaternion, as ROS' ``geometry_msgs/Pose`` and
``tf2_echo`` print it, scalar first here). Quaternions are normalised when within 1e-6 of unit length.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from controller.calibration.board import CalibrationError

__all__ = ["POSE_COLUMNS", "read_poses"]

POSE_COLUMNS = ("image", "x_m", "y_m", "z_m", "qw", "qx", "qy", "qz")


def _quat_matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def read_poses(path) -> list[tuple[Path, np.ndarray, np.ndarray]]:
    """``(image path, R (3, 3), t (3,) [m])`` of the flange in the base frame, one per CSV row.

    Raises:
        CalibrationError: a missing file or column, a number that does not parse, a quaternion far
            from unit length, or an image file that does not exist (one line naming the row).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise CalibrationError(f"--poses: {path}: cannot read ({e.strerror or type(e).__name__})") from None
    rows = list(csv.DictReader(text.splitlines()))
    missing = [c for c in POSE_COLUMNS if not rows or c not in rows[0]]
    if missing:
        raise CalibrationError(f"--poses: {path}: " + ("no rows" if not rows else f"missing column(s) {', '.join(missing)}"))
    out = []
    for i, row in enumerate(rows, start=2):  # line numbers: the header is line 1
        try:
            vals = [float(row[c]) for c in POSE_COLUMNS[1:]]
        except (TypeError, ValueError):
            raise CalibrationError(f"--poses: {path}: line {i}: a pose value is not a number") from None
        if not all(math.isfinite(v) for v in vals):
            raise CalibrationError(f"--poses: {path}: line {i}: a pose value is not finite")
        q = np.array(vals[3:])
        n = float(np.linalg.norm(q))
        if abs(n - 1) > 1e-6:
            raise CalibrationError(f"--poses: {path}: line {i}: quaternion norm {n:.9g}, must be 1 (± 1e-6)")
        image = Path(row["image"])
        image = image if image.is_absolute() else path.parent / image
        if not image.is_file():
            raise CalibrationError(f"--poses: {path}: line {i}: no such image {str(image)!r}")
        out.append((image, _quat_matrix(*(q / n)), np.array(vals[:3])))
    return out
