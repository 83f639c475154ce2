"""Grey-scale frames for calibration from a folder of images or a video file.

A folder gives every file with an image extension (:data:`IMAGE_EXTENSIONS`), sorted by name; a file
that is not a folder is opened as a video with ``cv2.VideoCapture`` and every ``step``-th frame is
used. Every frame must decode and all must share one size.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from controller.calibration.board import CalibrationError

__all__ = ["IMAGE_EXTENSIONS", "read_frames"]

IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")


def _image_frames(folder: Path) -> Iterator[tuple[str, np.ndarray]]:
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS)
    if not files:
        raise CalibrationError(f"--images: {folder} has no image files ({', '.join(IMAGE_EXTENSIONS)})")
    for p in files:
        img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise CalibrationError(f"--images: {p}: cannot read as an image")
        yield p.name, img


def _video_frames(path: Path, step: int) -> Iterator[tuple[str, np.ndarray]]:
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise CalibrationError(f"--images: {path}: neither a folder nor a video OpenCV can open")
        i = 0
        any_frame = False
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            any_frame = True
            if i % step == 0:
                yield f"{path.name}#{i}", frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
            i += 1
        if not any_frame:
            raise CalibrationError(f"--images: {path}: the video has no frames")
    finally:
        cap.release()


def read_frames(source, step: int = 1) -> list[tuple[str, np.ndarray]]:
    """``(name, grey image (H, W) uint8)`` for every frame of ``source`` (a folder or a video).

    Args:
        source: a folder of images or a video file.
        step: use every ``step``-th video frame (ignored for a folder).
    Raises:
        CalibrationError: missing source, an image that does not decode, no images, or mixed sizes.
    """
    path = Path(source)
    if step < 1:
        raise CalibrationError(f"--step: must be >= 1, got {step}")
    if not path.exists():
        raise CalibrationError(f"--images: {path}: no such folder or video")
    frames = list(_image_frames(path) if path.is_dir() else _video_frames(path, step))
    h, w = frames[0][1].shape[:2]
    for name, img in frames:
        if img.shape[:2] != (h, w):
            raise CalibrationError(f"--images: {name} is {img.shape[1]}x{img.shape[0]} px, "
                                   f"{frames[0][0]} is {w}x{h}: all frames must share one size")
    return frames
