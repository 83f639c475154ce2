"""A planar chessboard target: inner-corner grid and square size, and its corner coordinates.

The board frame is OpenCV's: corners on the z = 0 plane, x along a row (``cols`` corners), y down the
columns (``rows`` corners), in the order ``cv2.findChessboardCorners`` returns them (row by row).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

__all__ = ["CalibrationError", "Chessboard", "parse_board", "parse_grid"]

MIN_CORNERS = 3  # per side: cv2.findChessboardCorners needs at least a 3x3 inner-corner grid


class CalibrationError(ValueError):
    """Input calibration cannot use; the message is one line naming the option, file or limit."""


@dataclass(frozen=True)
class Chessboard:
    """A chessboard of ``cols × rows`` inner corners with squares of side ``square_m`` [m]."""

    cols: int
    rows: int
    square_m: float

    @property
    def pattern_size(self) -> tuple[int, int]:
        """OpenCV's ``patternSize`` (corners per row, per column)."""
        return self.cols, self.rows

    @property
    def n_corners(self) -> int:
        return self.cols * self.rows

    def object_points(self) -> np.ndarray:
        """Corner positions (cols·rows, 3) [m] in the board frame, in OpenCV's detection order."""
        j, i = np.mgrid[0:self.rows, 0:self.cols]
        xy = np.stack([i.ravel(), j.ravel()], axis=1) * self.square_m
        return np.hstack([xy, np.zeros((self.n_corners, 1))]).astype(np.float32)


def parse_board(text: str, square_m: float) -> Chessboard:
    """``"COLSxROWS"`` (inner corners, e.g. ``9x6``) and the square size [m] as a :class:`Chessboard`.

    Raises:
        CalibrationError: not ``COLSxROWS``, a side below 3 corners, or ``square_m`` not > 0.
    """
    cols, rows = parse_grid(text, square_m, MIN_CORNERS, "inner corners", "9x6")
    return Chessboard(cols, rows, float(square_m))


def parse_grid(text: str, square_m: float, minimum: int, unit: str, example: str) -> tuple[int, int]:
    """``(cols, rows)`` of ``"COLSxROWS"``, each side at least ``minimum`` ``unit`` (the messages' word),
    and ``square_m`` > 0 [m].

    Raises:
        CalibrationError: not ``COLSxROWS``, a side below ``minimum``, or ``square_m`` not > 0.
    """
    m = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", text or "")
    if not m:
        raise CalibrationError(f"--board: {text!r} is not COLSxROWS ({unit}, e.g. {example})")
    cols, rows = int(m.group(1)), int(m.group(2))
    if min(cols, rows) < minimum:
        raise CalibrationError(f"--board: {cols}x{rows} has a side below {minimum} {unit}")
    if not (np.isfinite(square_m) and square_m > 0):
        raise CalibrationError(f"--square: must be > 0 m, got {square_m!r}")
    return cols, rows
