"""CDR codec and the ROS 2-over-Zenoh driver against a fake ROS 2 peer (a Zenoh session on loopback)."""

import struct
import time

import numpy as np
import pytest

from controller.hardware.cdr import CdrError, Float64MultiArrayMsg, JointStateMsg
from controller.hardware.interface import DriverError
from controller.hardware.ros2 import Ros2Driver, default_branches
from tests.controller.zenoh_util import endpoint, zenoh_pair  # noqa: F401 (fixtures)


def test_cdr_layout_float64multiarray():
    b = Float64MultiArrayMsg(np.array([1.5, -2.0])).encode()
    # header | dim count 0 | data_offset 0 | data count 2 | (aligned to 8 from the payload start) 2 doubles
    expected = b"\x00\x01\x00\x00" + struct.pack("<III", 0, 0, 2) + b"\x00" * 4 + struct.pack("<dd", 1.5, -2.0)
    assert b == expected
    m = Float64MultiArrayMsg.decode(b)
    assert np.array_equal(m.data, [1.5, -2.0])
    m2 = Float64MultiArrayMsg.decode(Float64MultiArrayMsg(np.arange(3.0), [("x", 3, 3)], 0).encode())
    assert m2.dims == [("x", 3, 3)] and np.array_equal(m2.data, [0, 1, 2])


def test_cdr_layout_jointstate():
    m = JointStateMsg(5, 7, "base", ["j1"], np.array([0.25]), np.array([]), np.array([]))
    b = m.encode()
    exp = b"\x00\x01\x00\x00" + struct.pack("<iI", 5, 7) + struct.pack("<I", 5) + b"base\x00" + b"\x00" * 3
    exp += struct.pack("<I", 1) + struct.pack("<I", 3) + b"j1\x00" + b"\x00"  # name seq, pad to 4
    # position count at payload offset 32, then 4 pad bytes so the double starts at offset 40 (8-aligned)
    exp += struct.pack("<I", 1) + b"\x00" * 4 + struct.pack("<d", 0.25) + struct.pack("<II", 0, 0)
    assert b == exp
    d = JointStateMsg.decode(b)
    assert d.name == ["j1"] and d.stamp == pytest.approx(5 + 7e-9) and d.position.tolist() == [0.25]
    with pytest.raises(CdrError):
        JointStateMsg.decode(b[:-6])
    with pytest.raises(CdrError):
        JointStateMsg.decode(b"\x00\x00\x00\x00" + b[4:])


def test_driver_against_fake_ros2_peer(zenoh_pair):
    ctrl_session, ros_peer = zenoh_pair
    drv = Ros2Driver(ctrl_session)
    got: dict[str, list] = {}
    subs = [ros_peer.declare_subscriber(b.command_key, lambda s, k=b.command_key: got.setdefault(k, []).append(
        Float64MultiArrayMsg.decode(s.payload.to_bytes()).data)) for b in drv.branches]
    with pytest.raises(DriverError):
        drv.read()
    pubs = {b.name: ros_peer.declare_publisher(b.state_key) for b in default_branches()}
    deadline = time.monotonic() + 5
    q_expected = np.arange(16) * 0.1
    while time.monotonic() < deadline:
        for i, b in enumerate(drv.branches):
            names = list(reversed(b.joints))  # out of order: the driver reorders by name
            pos = q_expected[8 * i:8 * i + 8][::-1]
            pubs[b.name].put(JointStateMsg(100, 5, "", names, pos, pos * 0, pos * 0).encode())
        try:
            js = drv.read()
            break
        except DriverError:
            time.sleep(0.02)
    else:
        pytest.fail("no joint state through the fake ROS 2 peer")
    assert np.allclose(js.q, q_expected) and js.t == pytest.approx(100 + 5e-9)
    cmd = np.linspace(-0.5, 0.5, 16)
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and len(got) < 2:
        drv.command(cmd)
        time.sleep(0.02)
    assert np.allclose(got["r1/forward_velocity_controller/commands"][-1], cmd[:8])
    assert np.allclose(got["r2/forward_velocity_controller/commands"][-1], cmd[8:])
    time.sleep(0.15)
    with pytest.raises(DriverError, match="old"):
        drv.read()  # stale after 0.1 s without joint states
    with pytest.raises(ValueError):
        drv.command(np.full(16, np.nan))
    for s in subs:
        s.undeclare()
    drv.close()
