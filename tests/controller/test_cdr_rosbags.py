"""controller/hardware/cdr.py against rosbags' ROS 2 (Humble) CDR codec: the same bytes both ways."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore  # a dev dependency (pyproject [dev])

from controller.hardware.cdr import (
    CdrError,
    CompressedImageMsg,
    Float64MultiArrayMsg,
    ImageMsg,
    JointStateMsg,
)

TS = get_typestore(Stores.ROS2_HUMBLE)


def _header(sec, nsec, frame):
    H, T = TS.types["std_msgs/msg/Header"], TS.types["builtin_interfaces/msg/Time"]
    return H(stamp=T(sec=sec, nanosec=nsec), frame_id=frame)


def test_compressed_image_matches_rosbags():
    jpeg = bytes(range(256)) * 3 + b"\xff\xd9"
    ours = CompressedImageMsg(12.25, "camera_optical", "jpeg", jpeg).encode()
    M = TS.types["sensor_msgs/msg/CompressedImage"]
    ref = TS.serialize_cdr(M(header=_header(12, 250_000_000, "camera_optical"), format="jpeg",
                             data=np.frombuffer(jpeg, np.uint8)), M.__msgtype__)
    assert ours == bytes(ref)
    back = CompressedImageMsg.decode(bytes(ref))
    assert back.stamp == pytest.approx(12.25) and back.frame_id == "camera_optical" and back.format == "jpeg"
    assert back.data == jpeg
    with pytest.raises(CdrError, match="truncated"):
        CompressedImageMsg.decode(ours[:-10])


def test_image_matches_rosbags():
    img = np.arange(3 * 5 * 3, dtype=np.uint8).reshape(3, 5, 3)
    ours = ImageMsg(1.5, "cam", 3, 5, "bgr8", 0, 15, img.tobytes()).encode()
    M = TS.types["sensor_msgs/msg/Image"]
    ref = TS.serialize_cdr(M(header=_header(1, 500_000_000, "cam"), height=3, width=5, encoding="bgr8",
                             is_bigendian=0, step=15, data=img.reshape(-1)), M.__msgtype__)
    assert ours == bytes(ref)
    back = ImageMsg.decode(bytes(ref))
    assert (back.height, back.width, back.encoding, back.step) == (3, 5, "bgr8", 15) and back.data == img.tobytes()
    with pytest.raises(CdrError, match="height x step"):
        ImageMsg.decode(ImageMsg(0.0, "", 3, 5, "bgr8", 0, 16, img.tobytes()).encode())


def test_joint_state_and_float64_multiarray_match_rosbags():
    J = TS.types["sensor_msgs/msg/JointState"]
    ref = TS.serialize_cdr(J(header=_header(3, 4, "base"), name=["a", "bc"], position=np.array([0.5, -1.0]),
                             velocity=np.array([0.1, 0.2]), effort=np.zeros(0)), J.__msgtype__)
    ours = JointStateMsg(3, 4, "base", ["a", "bc"], np.array([0.5, -1.0]), np.array([0.1, 0.2])).encode()
    assert ours == bytes(ref)
    F, L = TS.types["std_msgs/msg/Float64MultiArray"], TS.types["std_msgs/msg/MultiArrayLayout"]
    ref = TS.serialize_cdr(F(layout=L(dim=[], data_offset=0), data=np.array([1.0, 2.0, 3.0])), F.__msgtype__)
    assert Float64MultiArrayMsg(np.array([1.0, 2.0, 3.0])).encode() == bytes(ref)
