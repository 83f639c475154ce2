r"""Chessboard detection with sub-pixel corners, and the choice of the views calibration uses.

Detection is OpenCV's calibration sample's: ``cv2.findChessboardCorners`` (adaptive threshold, image
normalisation) then ``cv2.cornerSubPix`` (11×11 window, 30 iterations or 0.001 px). A frame is
rejected, with the reason, when

- ``no board``: the board of the given size is not found;
- ``blurred``: the board's mean edge width (``cv2.estimateChessboardSharpness``, [px]; about 2.5–3.5
  on OpenCV's sharp left01–14 set, above 10 after a σ = 4 px Gaussian blur) exceeds ``max_edge_width``;
- ``duplicate view``: its corners lie within ``min_move`` × the image diagonal (mean corner distance)
  of a view already kept, e.g. a still board in consecutive video frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from controller.calibration.board import Chessboard

__all__ = ["DEFAULT_MAX_EDGE_WIDTH_PX", "DEFAULT_MIN_MOVE", "Rejection", "View", "corner_move", "detect_chessboard",
           "duplicate_of", "edge_width", "keep_unless_duplicate", "select_views"]

DEFAULT_MAX_EDGE_WIDTH_PX = 5.0
DEFAULT_MIN_MOVE = 0.005  # fraction of the image diagonal
_FIND_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
SUBPIX_WINDOW = (11, 11)
SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)


@dataclass(frozen=True)
class View:
    """A frame calibration uses: its name and the board's corners (N, 2) [px] (column, row).

    A chessboard view has all cols·rows corners in detection order and ``object_points`` None (the
    board's :meth:`~controller.calibration.board.Chessboard.object_points`); a ChArUco view
    (:mod:`.charuco`) the corners found, their ``ids`` (N,) and board coordinates ``object_points``
    (N, 3) [m], and no edge width (NaN).
    """

    name: str
    corners: np.ndarray
    edge_width_px: float
    object_points: np.ndarray | None = None
    ids: np.ndarray | None = None


@dataclass(frozen=True)
class Rejection:
    """A frame calibration does not use, and why (``no board``, ``blurred …``, ``duplicate view …``)."""

    name: str
    reason: str


def corner_move(a: View, b: View) -> float | None:
    """Mean distance [px] from ``a``'s corners to ``b``'s: all of them (chessboard views), or the ones the
    two share by id (ChArUco views; None when they share fewer than half of ``a``'s or ``a`` has more than
    half again as many corners as ``b``: a wider view of the board is not a duplicate)."""
    if a.ids is None:
        return float(np.linalg.norm(a.corners - b.corners, axis=1).mean())
    common, ia, ib = np.intersect1d(a.ids, b.ids, return_indices=True)
    if len(common) * 2 < len(a.ids) or len(a.ids) > 1.5 * len(b.ids):
        return None
    return float(np.linalg.norm(a.corners[ia] - b.corners[ib], axis=1).mean())


def duplicate_of(view: View, kept: list[View], image_diagonal_px: float,
                 min_move: float = DEFAULT_MIN_MOVE) -> str | None:
    """The reason ``view`` is a duplicate of one of ``kept`` (its corners moved less than ``min_move`` ×
    the image diagonal from that view's), or None."""
    limit = min_move * image_diagonal_px
    moves = [(m, v.name) for v in kept if (m := corner_move(view, v)) is not None]
    closest = min(moves, default=None)
    if closest is not None and closest[0] < limit:
        return f"duplicate view (mean corner move {closest[0]:.2f} px from {closest[1]} < {limit:.2f} px)"
    return None


def keep_unless_duplicate(view: View, views: list[View], rejected: list[Rejection], image_diagonal_px: float,
                          min_move: float = DEFAULT_MIN_MOVE) -> None:
    """Append ``view`` to ``views``, or to ``rejected`` with the reason when it duplicates one of them."""
    duplicate = duplicate_of(view, views, image_diagonal_px, min_move)
    if duplicate:
        rejected.append(Rejection(view.name, duplicate))
    else:
        views.append(view)


def detect_chessboard(gray: np.ndarray, board: Chessboard) -> np.ndarray | None:
    """The board's inner corners (cols·rows, 2) float32 [px] refined to sub-pixel, or None if not found."""
    ok, corners = cv2.findChessboardCorners(gray, board.pattern_size, flags=_FIND_FLAGS)
    if not ok:
        return None
    corners = cv2.cornerSubPix(gray, corners, SUBPIX_WINDOW, (-1, -1), SUBPIX_CRITERIA)
    return corners.reshape(-1, 2)


def edge_width(gray: np.ndarray, board: Chessboard, corners: np.ndarray) -> float:
    """Mean width [px] of the board's black/white edges (``cv2.estimateChessboardSharpness``)."""
    return float(cv2.estimateChessboardSharpness(gray, board.pattern_size, corners.reshape(-1, 1, 2))[0][0])


def select_views(frames, board: Chessboard, max_edge_width: float = DEFAULT_MAX_EDGE_WIDTH_PX,
                 min_move: float = DEFAULT_MIN_MOVE) -> tuple[list[View], list[Rejection]]:
    """Detect the board in every ``(name, grey image)`` frame; the views kept and the frames rejected.

    Args:
        frames: ``(name, grey image (H, W) uint8)`` pairs, one image size.
        board: the target.
        max_edge_width: blur limit [px] (see the module docstring).
        min_move: a view moving less than this fraction of the image diagonal from a kept one is a
            duplicate.
    """
    views: list[View] = []
    rejected: list[Rejection] = []
    for name, gray in frames:
        corners = detect_chessboard(gray, board)
        if corners is None:
            rejected.append(Rejection(name, "no board"))
            continue
        width = edge_width(gray, board, corners)
        if width > max_edge_width:
            rejected.append(Rejection(name, f"blurred (edge width {width:.2f} px > {max_edge_width:g} px)"))
            continue
        keep_unless_duplicate(View(name, corners, width), views, rejected, float(np.hypot(*gray.shape[:2])), min_move)
    return views, rejected
