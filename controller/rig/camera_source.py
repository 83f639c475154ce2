r"""The rig file's ``[camera.source]``: where R2's camera images come from.

=============================  ==================================================================
key                            meaning
=============================  ==================================================================
``kind``                       ``"sim"`` (the simulator renders them), ``"ros2"`` (a ROS 2 image
                               topic through zenoh-bridge-ros2dds) or ``"opencv"`` (a capture
                               device, URL, video file or GStreamer pipeline)
``key`` (ros2, optional)       the Zenoh key of the topic: ROS ``/camera/image_raw/compressed`` is
                               ``camera/image_raw/compressed`` (the default; ``camera/image_raw``
                               for ``sensor_msgs/msg/Image``)
``message_type`` (ros2, opt.)  ``sensor_msgs/msg/CompressedImage`` (default; JPEG or PNG, as
                               image_transport's ``compressed`` plugin sends) or
                               ``sensor_msgs/msg/Image`` (``bgr8``, ``rgb8`` or ``mono8``)
``device`` (opencv)            a capture device index (integer) or a string: URL, video file or
                               GStreamer pipeline (``cv2.VideoCapture``'s argument)
``api`` (opencv, optional)     ``"any"`` (default), ``"v4l2"``, ``"gstreamer"`` or ``"ffmpeg"``
=============================  ==================================================================

Every problem is one line ``<file>: camera.source.<key>: <what>``.
"""

from __future__ import annotations

from dataclasses import dataclass

from controller.bus.keys import CAMERA_IMAGE_KEY, CAMERA_RAW_IMAGE_KEY
from controller.rig.driver import check_key
from controller.rig.tables import Table

__all__ = ["CAMERA_SOURCE_KINDS", "IMAGE_TYPES", "OPENCV_APIS", "CameraSourceSpec", "read_camera_source"]

CAMERA_SOURCE_KINDS = ("sim", "ros2", "opencv")
COMPRESSED, RAW = "sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/Image"
IMAGE_TYPES = {COMPRESSED: CAMERA_IMAGE_KEY, RAW: CAMERA_RAW_IMAGE_KEY}  # type -> default key
OPENCV_APIS = ("any", "v4l2", "gstreamer", "ffmpeg")


@dataclass(frozen=True)
class CameraSourceSpec:
    """``[camera.source]``: ``kind``; for ros2 the topic's Zenoh ``key`` and ``message_type``; for
    opencv the ``device`` (index or string) and capture ``api``."""

    kind: str
    key: str | None = None
    message_type: str | None = None
    device: int | str | None = None
    api: str = "any"

    @property
    def compressed(self) -> bool:
        return self.message_type == COMPRESSED


def read_camera_source(t: Table) -> CameraSourceSpec:
    """Read ``[camera.source]`` (table ``t``); RigFileError on a problem."""
    kind = t.choice("kind", CAMERA_SOURCE_KINDS, "camera source kind")
    out = CameraSourceSpec(kind)
    if kind == "ros2":
        mtype = t.string("message_type", optional=True, default=COMPRESSED)
        if mtype not in IMAGE_TYPES:
            raise t.error("message_type", f"{mtype!r} is not supported; one of {sorted(IMAGE_TYPES)}")
        key = check_key(t, "key", t.string("key", optional=True, default=IMAGE_TYPES[mtype]))
        out = CameraSourceSpec(kind, key=key, message_type=mtype)
    elif kind == "opencv":
        device = t.value("device")
        if isinstance(device, bool) or not isinstance(device, (int, str)) or device == "":
            raise t.error("device", "expected a capture device index (integer) or a URL, file or GStreamer pipeline "
                                    "(non-empty string)")
        if isinstance(device, int) and device < 0:
            raise t.error("device", f"= {device}: a device index is ≥ 0")
        api = t.string("api", optional=True, default="any")
        if api not in OPENCV_APIS:
            raise t.error("api", f"{api!r} is not one of {list(OPENCV_APIS)}")
        out = CameraSourceSpec(kind, device=device, api=api)
    t.done()
    return out
