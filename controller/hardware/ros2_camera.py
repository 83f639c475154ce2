"""A ROS 2 camera over Zenoh: ``sensor_msgs/msg/CompressedImage`` or ``sensor_msgs/msg/Image`` on one key.

zenoh-bridge-ros2dds maps the ROS topic ``/camera/image_raw/compressed`` to the Zenoh key
``camera/image_raw/compressed`` with CDR payloads (as :mod:`controller.hardware.ros2` does for the
robots). :class:`Ros2Camera` keeps only the newest frame, still encoded: decoding and tracking happen
in the vision child process (:class:`controller.tracker.process.TrackerProcess`), never on the
control loop's GIL. Stamps are the message header's (ROS time [s], the clock of the joint states).
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass

import zenoh

from controller.hardware.cdr import CdrError, CompressedImageMsg, ImageMsg

log = logging.getLogger(__name__)

RAW_ENCODINGS = ("bgr8", "rgb8", "mono8")

__all__ = ["EncodedFrame", "RAW_ENCODINGS", "Ros2Camera", "image_kind"]


@dataclass(frozen=True)
class EncodedFrame:
    """One camera image as it came: ``kind`` ``"jpeg"``/``"png"`` (``data`` the file bytes) or a raw
    encoding of :data:`RAW_ENCODINGS` (``data`` rows of ``width``×``height`` [px]); ``stamp`` the
    header's time [s]; ``seq`` a running index of this source; ``t_rx`` monotonic receive time [s]."""

    seq: int
    stamp: float
    kind: str
    data: bytes
    width: int = 0
    height: int = 0
    t_rx: float = 0.0


def image_kind(fmt: str) -> str | None:
    """``"jpeg"`` or ``"png"`` from a CompressedImage ``format`` (``"jpeg"``, or image_transport's
    ``"bgr8; jpeg compressed bgr8"``); None for anything else."""
    f = fmt.lower()
    return "png" if "png" in f else "jpeg" if ("jpeg" in f or "jpg" in f) else None


class Ros2Camera:
    """Subscriber of one image topic; :meth:`wait_next` hands out the newest frame after a given seq.

    Args:
        session: the Zenoh session (the controller's; the camera's bridge publishes with the robot role).
        key: the topic's Zenoh key. compressed: CompressedImage (True) or Image (False).
    Bad payloads are counted in ``decode_errors`` (and logged once a second), never raised.
    """

    def __init__(self, session: zenoh.Session, key: str, compressed: bool = True) -> None:
        self.key, self.compressed = key, compressed
        self.received = self.decode_errors = 0
        self._latest: EncodedFrame | None = None
        self._cond = threading.Condition()
        self._closed = False
        self._last_warn = 0.0
        self._sub = session.declare_subscriber(key, self._on_sample)

    def _bad(self, why: str) -> None:
        self.decode_errors += 1
        now = time.monotonic()
        if now - self._last_warn > 1.0:
            self._last_warn = now
            log.warning("bad image on %s: %s (%d so far)", self.key, why, self.decode_errors)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            raw = sample.payload.to_bytes()
            if self.compressed:
                m = CompressedImageMsg.decode(raw)
                kind = image_kind(m.format)
                if kind is None:
                    return self._bad(f"CompressedImage format {m.format!r} is neither jpeg nor png")
                w = h = 0
            else:
                m = ImageMsg.decode(raw)
                kind, w, h = m.encoding, m.width, m.height
                if kind not in RAW_ENCODINGS:
                    return self._bad(f"Image encoding {kind!r} is not one of {list(RAW_ENCODINGS)}")
                if m.step != w * (1 if kind == "mono8" else 3):
                    return self._bad(f"Image step {m.step} for {w} px of {kind} (padded rows are not supported)")
        except (CdrError, UnicodeDecodeError) as e:
            return self._bad(str(e))
        with self._cond:
            self.received += 1
            self._latest = EncodedFrame(self.received, m.stamp, kind, m.data, w, h, time.monotonic())
            self._cond.notify_all()

    def latest(self) -> EncodedFrame | None:
        return self._latest

    def wait_next(self, after_seq: int, timeout: float | None = None) -> EncodedFrame | None:
        """The newest frame with ``seq > after_seq``, waiting up to ``timeout`` [s]; None if none came
        (or the camera was closed)."""
        with self._cond:
            self._cond.wait_for(lambda: self._closed or (self._latest is not None and self._latest.seq > after_seq),
                                timeout)
            f = self._latest
            return None if self._closed or f is None or f.seq <= after_seq else f

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        try:
            self._sub.undeclare()
        except zenoh.ZError:
            pass
