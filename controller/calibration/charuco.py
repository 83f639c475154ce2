r"""ChArUco targets: a chessboard with an ArUco marker in every white square, detected by OpenCV's
``cv2.aruco.CharucoDetector``.

The markers name the corners, so a partly visible or partly occluded board still gives corners with
known board coordinates: a ChArUco view may reach the image's corners and edges where a plain
chessboard (found whole or not at all) cannot. ``COLSxROWS`` counts **squares** here (OpenCV's
``CharucoBoard`` size; its inner corners are ``(COLS − 1) × (ROWS − 1)``), ``--square`` and
``--marker`` are the square's and the marker's side [m]; the dictionary is one of OpenCV's predefined
ones (``DICT_5X5_100`` by default).

A frame is rejected, with the reason, when

- ``no board``: fewer than :data:`MIN_CORNERS` ChArUco corners were found, or they are collinear
  (``CharucoBoard.checkCharucoCornersCollinear``: no homography, no pose);
- ``duplicate view``: the corners it shares with a view already kept moved on average less than
  ``min_move`` × the image diagonal (and it has no more than half again as many corners).

There is no blur test: the chessboard's edge width (``cv2.estimateChessboardSharpness``) needs the
whole grid; a blurred ChArUco board loses its markers' bits and gives ``no board``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from controller.calibration.board import CalibrationError, parse_grid
from controller.calibration.detect import DEFAULT_MIN_MOVE, Rejection, View, keep_unless_duplicate

__all__ = ["DEFAULT_DICTIONARY", "MIN_CORNERS", "CharucoTarget", "detect_charuco", "parse_charuco",
           "select_charuco_views"]

DEFAULT_DICTIONARY = "DICT_5X5_100"
MIN_CORNERS = 6  # a homography and a pose need well more than 4 points
MIN_SQUARES = 3


def _dictionaries() -> list[str]:
    return sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_") and n.upper() == n)


@dataclass(frozen=True)
class CharucoTarget:
    """A ChArUco board of ``cols × rows`` squares of side ``square_m`` with markers of side ``marker_m``
    [m] from the OpenCV dictionary ``dictionary``; ``legacy``: the pre-4.6 layout of boards with an
    even number of rows (calib.io's and OpenCV < 4.6's)."""

    cols: int
    rows: int
    square_m: float
    marker_m: float
    dictionary: str = DEFAULT_DICTIONARY
    legacy: bool = False

    @property
    def n_corners(self) -> int:
        return (self.cols - 1) * (self.rows - 1)

    def cv_board(self) -> cv2.aruco.CharucoBoard:
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        b = cv2.aruco.CharucoBoard((self.cols, self.rows), self.square_m, self.marker_m, d)
        b.setLegacyPattern(self.legacy)
        return b

    def corner_points(self) -> np.ndarray:
        """Inner-corner positions (n_corners, 3) [m] in the board frame, indexed by ChArUco id."""
        return np.asarray(self.cv_board().getChessboardCorners(), dtype=np.float32).reshape(-1, 3)


def parse_charuco(text: str, square_m: float, marker_m, dictionary: str = DEFAULT_DICTIONARY,
                  legacy: bool = False) -> CharucoTarget:
    """``"COLSxROWS"`` (squares), the square and marker sides [m] and the dictionary as a :class:`CharucoTarget`.

    Raises:
        CalibrationError: not ``COLSxROWS``, a side below 3 squares, a side not > 0, markers not smaller
            than the squares, an unknown dictionary, or a board with more markers than the dictionary.
    """
    cols, rows = parse_grid(text, square_m, MIN_SQUARES, "squares", "8x6")
    if marker_m is None:
        raise CalibrationError("--marker: required with --charuco (the marker's side [m])")
    if not (np.isfinite(marker_m) and 0 < marker_m < square_m):
        raise CalibrationError(f"--marker: must be > 0 m and smaller than --square {square_m:g} m, got {marker_m!r}")
    known = _dictionaries()
    if dictionary not in known:
        raise CalibrationError(f"--dictionary: {dictionary!r} is not an OpenCV ArUco dictionary "
                               f"({', '.join(known[:4])}, ...)")
    need = cols * rows // 2
    size = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary)).bytesList.shape[0]
    if need > size:
        raise CalibrationError(f"--board: {cols}x{rows} needs {need} markers, {dictionary} has {size}")
    return CharucoTarget(cols, rows, float(square_m), float(marker_m), dictionary, legacy)


def detect_charuco(gray: np.ndarray, target: CharucoTarget, detector=None) -> tuple[np.ndarray, np.ndarray] | None:
    """The ChArUco corners found ``(ids (N,) int, corners (N, 2) float32 [px])``, or None if fewer than
    :data:`MIN_CORNERS` or collinear. ``detector``: a ``cv2.aruco.CharucoDetector`` to reuse."""
    detector = detector or cv2.aruco.CharucoDetector(target.cv_board())
    corners, ids, _, _ = detector.detectBoard(gray)
    if ids is None or len(ids) < MIN_CORNERS:
        return None
    if detector.getBoard().checkCharucoCornersCollinear(ids):
        return None
    return ids.ravel().astype(np.int64), corners.reshape(-1, 2).astype(np.float32)


def select_charuco_views(frames, target: CharucoTarget,
                         min_move: float = DEFAULT_MIN_MOVE) -> tuple[list[View], list[Rejection]]:
    """Detect the board in every ``(name, grey image)`` frame; the views kept (each with its corners'
    board coordinates in ``object_points``) and the frames rejected (module docstring)."""
    detector = cv2.aruco.CharucoDetector(target.cv_board())
    board_points = target.corner_points()
    views: list[View] = []
    rejected: list[Rejection] = []
    for name, gray in frames:
        found = detect_charuco(gray, target, detector)
        if found is None:
            rejected.append(Rejection(name, "no board"))
            continue
        ids, corners = found
        keep_unless_duplicate(View(name, corners, float("nan"), object_points=board_points[ids], ids=ids), views,
                              rejected, float(np.hypot(*gray.shape[:2])), min_move)
    return views, rejected
