"""OpenCV capture in the vision child process (``[camera.source] kind = "opencv"``): open it, take frames.

A device index, URL or GStreamer pipeline is read as fast as it delivers; a video file is played at its
own frame rate (32 Hz when it has none) and loops, so a recorded clip can stand in for a camera.
"""

from __future__ import annotations

import time

__all__ = ["CAPTURE_APIS", "next_frame", "open_capture"]

CAPTURE_APIS = {"any": "CAP_ANY", "v4l2": "CAP_V4L2", "gstreamer": "CAP_GSTREAMER", "ffmpeg": "CAP_FFMPEG"}


def open_capture(device, api: str = "any"):
    """``cv2.VideoCapture(device, api)`` opened, or None."""
    import cv2

    cap = cv2.VideoCapture(device, getattr(cv2, CAPTURE_APIS[api]))
    return cap if cap.isOpened() else None


def next_frame(cap, res, state: dict):
    """``(BGR image | None, stamp [s, time.time()])``: the next frame of ``cap``. ``state``: ``file`` (a video
    file: paced at ``period`` [s] from ``next``, and looping), ``sized`` (False until the first frame,
    whose ``("size", w, h)`` goes to ``res``)."""
    import cv2

    if state["file"]:
        time.sleep(max(0.0, state["next"] - time.monotonic()))
        state["next"] = max(state["next"] + state["period"], time.monotonic() - state["period"])
    ok, img = cap.read()
    if not ok and state["file"]:
        cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
        ok, img = cap.read()
    stamp = time.time()
    if ok and not state["sized"]:
        state["sized"] = True
        res.put(("size", img.shape[1], img.shape[0]))
    return (img, stamp) if ok else (None, stamp)
