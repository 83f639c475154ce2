"""The console's camera calibration session (the Calibrate page): the board, the views captured from
the newest camera frame, their coverage, the calibration and its camera_info YAML.

One session per console, shared by its operators (one camera, one calibration at a time). Detection,
calibration and the file are ``controller.calibration``'s and ``controller.rig.camera_info``'s, the
same as ``fovcam calibrate intrinsics``. The images are the frames as the console receives them
(their size is the file's ``image_width`` × ``image_height``).
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from controller.calibration import CalibrationError, parse_board
from controller.calibration.charuco import DEFAULT_DICTIONARY, detect_charuco, parse_charuco
from controller.calibration.coverage import coverage
from controller.calibration.detect import (
    DEFAULT_MAX_EDGE_WIDTH_PX,
    View,
    detect_chessboard,
    duplicate_of,
    edge_width,
)
from controller.calibration.intrinsics import (
    MIN_VIEWS,
    IntrinsicCalibration,
    calibrate_intrinsics,
    calibration_flags,
)

__all__ = ["BoardSpec", "CalibrationSession", "decode_gray"]

SHOWN_FRAMES = 8  # frames shown by the latest detections, for a capture naming one of them
_PREVIEW_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK


@dataclass(frozen=True)
class BoardSpec:
    """The target: ``kind`` ``chessboard`` (``cols × rows`` inner corners) or ``charuco`` (squares, with
    ``marker_m`` and ``dictionary``); ``square_m`` [m]."""

    kind: str = "chessboard"
    cols: int = 9
    rows: int = 6
    square_m: float = 0.025
    marker_m: float | None = None
    dictionary: str = DEFAULT_DICTIONARY

    def target(self):
        """The parsed target (:class:`~controller.calibration.board.Chessboard` or ``CharucoTarget``).

        Raises:
            CalibrationError: the spec is not a board (one line naming the field).
        """
        text = f"{self.cols}x{self.rows}"
        if self.kind == "charuco":
            return parse_charuco(text, self.square_m, self.marker_m, self.dictionary)
        return parse_board(text, self.square_m)


def decode_gray(jpeg: bytes | None) -> np.ndarray | None:
    """The grey image of a JPEG frame, or None."""
    if not jpeg:
        return None
    return cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)


class CalibrationSession:
    """Board, captured views and the latest calibration; every method is thread-safe."""

    def __init__(self, spec: BoardSpec | None = None):
        self._lock = threading.Lock()
        self.spec = spec or BoardSpec()
        self._target = self.spec.target()
        self.views: list[View] = []
        self.size: tuple[int, int] | None = None
        self.result: IntrinsicCalibration | None = None
        self.camera_name = "camera"
        self._shown: deque[tuple[int, bytes]] = deque(maxlen=SHOWN_FRAMES)  # (seq, JPEG) the detections looked at

    def set_board(self, spec: BoardSpec) -> None:
        """Use ``spec`` (raises CalibrationError if it is not a board); a new board drops the captures."""
        target = spec.target()
        with self._lock:
            if spec != self.spec:
                self.views, self.size, self.result = [], None, None
            self.spec, self._target = spec, target

    def clear(self) -> None:
        with self._lock:
            self.views, self.size, self.result = [], None, None

    def _detect(self, gray: np.ndarray, preview: bool):
        """``(corners (N, 2), ids or None, object points or None)`` or None."""
        t = self._target
        if self.spec.kind == "charuco":
            found = detect_charuco(gray, t)
            return None if found is None else (found[1], found[0], t.corner_points()[found[0]])
        if preview:  # the live overlay: a quick rejection of frames without a board, no sub-pixel step
            ok, c = cv2.findChessboardCorners(gray, t.pattern_size, flags=_PREVIEW_FLAGS)
            return (c.reshape(-1, 2), None, None) if ok else None
        c = detect_chessboard(gray, t)
        return None if c is None else (c, None, None)

    def detect(self, seq: int, jpeg: bytes, gray: np.ndarray) -> dict:
        """The live overlay of frame ``seq``: the board's corners [px] (column, row) or none; the frame
        becomes the :attr:`shown` one."""
        found = self._detect(gray, preview=True)
        h, w = gray.shape[:2]
        with self._lock:
            if not self._shown or self._shown[-1][0] != seq:
                self._shown.append((seq, jpeg))
        return {"width": w, "height": h, "found": found is not None,
                "corners": [] if found is None else np.round(found[0], 2).tolist()}

    def shown(self, seq: int | None = None) -> tuple[int, bytes] | None:
        """``(seq, JPEG)`` of the frame detection ``seq`` looked at (one of the last :data:`SHOWN_FRAMES`:
        pages polling side by side), or of the last one; None if there is none."""
        with self._lock:
            if seq is None:
                return self._shown[-1] if self._shown else None
            return next((f for f in self._shown if f[0] == seq), None)

    def capture(self, name: str, gray: np.ndarray) -> View:
        """Add the view of ``gray``.

        Raises:
            CalibrationError: no board, a blurred chessboard, another image size than the views so far,
                or a duplicate of a captured view.
        """
        found = self._detect(gray, preview=False)
        if found is None:
            raise CalibrationError(f"no {self.spec.cols}x{self.spec.rows} {self.spec.kind} in the newest frame")
        corners, ids, obj = found
        h, w = gray.shape[:2]
        width = edge_width(gray, self._target, corners) if ids is None else float("nan")
        if width > DEFAULT_MAX_EDGE_WIDTH_PX:
            raise CalibrationError(f"blurred (edge width {width:.2f} px > {DEFAULT_MAX_EDGE_WIDTH_PX:g} px): "
                                   "hold the board still")
        view = View(name, corners, width, object_points=obj, ids=ids)
        with self._lock:
            if self.size is not None and self.size != (w, h):
                raise CalibrationError(f"the frame is {w}x{h} px, the views so far {self.size[0]}x{self.size[1]}")
            duplicate = duplicate_of(view, self.views, float(np.hypot(w, h)))
            if duplicate:
                raise CalibrationError(f"{duplicate}: move the board")
            self.views.append(view)
            self.size = (w, h)
            self.result = None
        return view

    def coverage(self) -> dict:
        """Corner counts in the 4×3 grid (rows top first) and the spans [fraction of the image]."""
        with self._lock:
            views, size = list(self.views), self.size
        if not views:
            return {"counts": [[0] * 4 for _ in range(3)], "cells": 0, "x_span": None, "y_span": None}
        c = coverage([v.corners for v in views], size)
        return {"counts": c.counts.tolist(), "cells": c.covered_cells, "x_span": list(c.x_span),
                "y_span": list(c.y_span)}

    def calibrate(self, radial: int = 2, zero_tangent: bool = False, fix_principal_point: bool = False,
                  camera_name: str = "camera") -> IntrinsicCalibration:
        """Calibrate from the captured views (at least :data:`MIN_VIEWS`); the default holds k3 (ROS')."""
        with self._lock:
            views, size = list(self.views), self.size
        if len(views) < MIN_VIEWS:
            raise CalibrationError(f"{len(views)} view(s) captured, calibration needs at least {MIN_VIEWS}")
        flags = calibration_flags(radial, zero_tangent, fix_principal_point)
        result = calibrate_intrinsics(views, self._target if self.spec.kind == "chessboard" else None, size, flags)
        with self._lock:
            self.result, self.camera_name = result, camera_name
        return result

    def camera_info(self):
        """The latest calibration as a ROS :class:`~controller.rig.camera_info.CameraInfo`.

        Raises:
            CalibrationError: nothing calibrated since the last capture.
        """
        with self._lock:
            result, name = self.result, self.camera_name
        if result is None:
            raise CalibrationError("no calibration yet: capture views, then calibrate")
        return result.camera_info(name)
