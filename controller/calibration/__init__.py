"""Camera calibration: a chessboard's geometry (:mod:`.board`), frames from a folder or a video
(:mod:`.frames`), board detection and view selection (:mod:`.detect`), OpenCV's intrinsic calibration
with its error and coverage figures (:mod:`.intrinsics`), and the printed report (:mod:`.report`).

Every problem with the input raises :class:`CalibrationError`, one line naming the option, file or
limit; ``fovcam calibrate`` prints it and exits 2.
"""

from controller.calibration.board import CalibrationError, Chessboard, parse_board

__all__ = ["CalibrationError", "Chessboard", "parse_board"]
