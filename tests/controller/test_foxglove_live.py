"""``fovcam foxglove``: a client speaking the Foxglove WebSocket protocol subscribes to the camera and
the transform tree and receives them, decoded with the advertised schemas; the server offers no
capability a client could write with, and by default it is not reachable on a non-loopback address."""

import base64
import json
import os
import socket
import struct
import subprocess
import sys
import threading
import time

import cv2
import numpy as np
import pytest
from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory
from websockets.sync.client import connect

from controller.bus.keys import Keys
from controller.bus.messages import Frames, State, camera_attachment
from controller.bus.session import JsonPublisher, open_session
from controller.foxglove.bridge import FoxgloveBridge
from controller.foxglove.convert import to_dict
from controller.foxglove.frames import optical_frame, tip_frame
from controller.kinematics.model import evaluate_model
from controller.runtime.core import model_frames
from controller.sim.setup import sim_setup
from tests.controller.zenoh_util import bus, endpoint, free_port  # noqa: F401 (fixtures)

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


def _jpeg(k: int) -> bytes:
    img = np.zeros((48, 64, 3), np.uint8)
    img[:, k % 64] = 255
    return cv2.imencode(".jpg", img)[1].tobytes()


@pytest.fixture
def controller_bus(endpoint, bus):  # noqa: F811
    """A controller-role session publishing frames, camera and state at ≈ 50 Hz until the test ends."""
    setup = sim_setup(0, "typical")
    frames = model_frames(evaluate_model(setup.platform, np.zeros(16), setup.a_true))
    s = open_session(listen=True, endpoint=endpoint, role="controller", system="fx")
    k = Keys("fx")
    pubs = {n: JsonPublisher(s, key) for n, key in (("frames", k.frames), ("camera", k.camera_jpeg), ("state", k.state))}
    stop = threading.Event()

    def run():
        i = 0
        while not stop.wait(0.02):
            t = i * 0.02
            pubs["frames"].put(Frames(t, frames.tolist(), frames.tolist()))
            pubs["camera"].put(_jpeg(i), attachment=camera_attachment(i, t, time.time(), 64, 48))
            pubs["state"].put(State(t=t, q=[0.0] * 16, q_dot=[0.0] * 16))
            i += 1

    th = threading.Thread(target=run, daemon=True)
    th.start()
    yield frames
    stop.set()
    th.join(5)
    s.close()


def _receive(port: int, topics: tuple[str, ...], want: int = 3, timeout_s: float = 20.0):
    """Subscribe to ``topics``; returns (server info, advertised channels, {topic: [decoded messages]})."""
    with connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS, open_timeout=10) as ws:
        assert ws.subprotocol in SUBPROTOCOLS
        info, channels = None, {}
        while info is None or not set(topics) <= {c["topic"] for c in channels.values()}:
            msg = json.loads(ws.recv(timeout=timeout_s))
            if msg["op"] == "serverInfo":
                info = msg
            elif msg["op"] == "advertise":
                channels.update({c["id"]: c for c in msg["channels"]})
        by_topic = {c["topic"]: c for c in channels.values()}
        subs = {i + 1: by_topic[t] for i, t in enumerate(topics)}
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": i, "channelId": c["id"]}
                                                                 for i, c in subs.items()]}))
        decoders = {i: DecoderFactory().decoder_for(c["encoding"], Schema(id=0, name=c["schemaName"],
                                                                          encoding=c["schemaEncoding"],
                                                                          data=base64.b64decode(c["schema"])))
                    for i, c in subs.items()}
        got: dict[str, list] = {t: [] for t in topics}
        deadline = time.monotonic() + timeout_s
        while min(len(v) for v in got.values()) < want and time.monotonic() < deadline:
            data = ws.recv(timeout=timeout_s)
            if isinstance(data, bytes) and data[0] == 0x01:  # Message Data: op, subscription id, log time, payload
                sub_id, _log_time = struct.unpack_from("<IQ", data, 1)
                got[subs[sub_id]["topic"]].append(to_dict(decoders[sub_id](data[13:])))
    return info, by_topic, got


def test_client_subscribes_to_camera_and_transforms(controller_bus, endpoint):
    viewer = open_session(listen=False, endpoint=endpoint, role="viewer", system="fx")
    bridge = FoxgloveBridge(viewer, "fx", port=0)
    try:
        info, channels, got = _receive(bridge.port, ("/camera/compressed", "/tf"))
    finally:
        bridge.close()
        viewer.close()
    assert info["capabilities"] == []  # read-only: no clientPublish, parameters, services
    assert channels["/tf"]["schemaName"] == "foxglove.FrameTransforms"
    assert channels["/camera/compressed"]["schemaName"] == "foxglove.CompressedImage"
    img = got["/camera/compressed"][-1]
    assert img["format"] == "jpeg" and img["frame_id"] == optical_frame()
    assert cv2.imdecode(np.frombuffer(img["data"], np.uint8), cv2.IMREAD_COLOR).shape == (48, 64, 3)
    tf = got["/tf"][-1]["transforms"]
    children = {t["child_frame_id"] for t in tf}
    assert len(tf) == 44 and {tip_frame("est"), tip_frame("true"), optical_frame("est")} <= children


def test_the_bridge_draws_the_rigs_camera(controller_bus, endpoint):
    """``fovcam foxglove --rig``'s view: the live calibration is the rig camera's (here a 640×480 one)."""
    from controller.foxglove.view import RunView
    from controller.kinematics.camera import Intrinsics

    K = Intrinsics(width=640, height=480, fx=800.0, fy=806.0, cx=322.0, cy=238.0, fov_width=400, fov_height=300)
    viewer = open_session(listen=False, endpoint=endpoint, role="viewer", system="fx")
    bridge = FoxgloveBridge(viewer, "fx", port=0, view=RunView(K=K))
    try:
        _, _, got = _receive(bridge.port, ("/camera/calibration",), want=1)
    finally:
        bridge.close()
        viewer.close()
    cal = got["/camera/calibration"][-1]
    s = cal["width"] / 640  # 1 before the first image, the image's scale after it
    assert cal["width"] / cal["height"] == 640 / 480 and cal["K"][0] == pytest.approx(800.0 * s)
    assert cal["K"][2] == pytest.approx(322.0 * s) and cal["K"][5] == pytest.approx(238.0 * cal["height"] / 480)


def _lan_address() -> str:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.connect(("192.0.2.1", 9))  # no packet is sent: this only picks the outgoing interface's address
        return s.getsockname()[0]


def test_bridge_binds_loopback_only_by_default(endpoint, bus):  # noqa: F811
    lan = _lan_address()
    assert not lan.startswith("127."), lan
    port = free_port()
    p = subprocess.Popen([sys.executable, "-m", "controller.cli", "foxglove", "--system", "fx", "--port", str(port),
                          "--endpoint", endpoint], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         env=dict(os.environ), text=True)
    try:
        line = ""
        deadline = time.monotonic() + 30
        while "serving" not in line and time.monotonic() < deadline and p.poll() is None:
            line = p.stderr.readline()
        assert f"on ws://127.0.0.1:{port} (read-only)" in line, line
        with socket.create_connection(("127.0.0.1", port), timeout=5):
            pass
        with pytest.raises(ConnectionRefusedError):
            socket.create_connection((lan, port), timeout=5).close()
    finally:
        p.terminate()
        p.wait(timeout=20)
    assert p.returncode == 0


def test_bad_options_one_line_exit_2():
    for argv, msg in ((["--port", "70000"], "--port must be in [0, 65535], got 70000"),
                      (["--host", "example.org"], "--host must be an IP address, got 'example.org'"),
                      (["--rig", "/nonexistent.toml"], "--rig: /nonexistent.toml: ")):
        out = subprocess.run([sys.executable, "-m", "controller.cli", "foxglove", *argv], capture_output=True,
                             text=True, timeout=60)
        err = out.stderr.strip()
        assert out.returncode == 2 and err.startswith(f"fovcam foxglove: {msg}") and "\n" not in err, out.stderr
