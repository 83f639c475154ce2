"""Fast unit tests (no Zenoh): auth + lease, trajectory parsing, scene conversions, store, viser stop."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from controller.bus.fields import ValidationError
from controller.bus.messages import Frames, State
from controller.kinematics import dq
from server.auth import Lease, Principal, TokenAuth, load_tokens
from server.scene import pose_to_viser
from server.scene_parts import quat_from_z, schematic_frames
from server.store import StateStore
from server.trajectories import circle_csv, from_csv, from_json, preview


def test_load_tokens_file_and_env(tmp_path):
    f = tmp_path / "tokens.json"
    f.write_text(json.dumps([{"token": "x" * 20, "role": "viewer", "name": "remote"}]))
    toks = load_tokens({"FOVCAM_TOKENS_FILE": str(f), "FOVCAM_OPERATOR_TOKEN": "o" * 20})
    assert toks == {"x" * 20: ("viewer", "remote"), "o" * 20: ("operator", "operator")}
    f.write_text(json.dumps([{"token": "short", "role": "viewer"}]))
    with pytest.raises(ValueError, match="16 chars"):
        load_tokens({"FOVCAM_TOKENS_FILE": str(f)})
    a = TokenAuth(toks)
    assert (
        a.check("x" * 20) == Principal("remote", "viewer") and a.check("nope") is None and a.check("") is None
    )


def test_lease_expires_and_is_exclusive():
    lease = Lease(ttl_s=0.05)
    a, b, root = Principal("a", "operator"), Principal("b", "operator"), Principal("r", "admin")
    assert lease.acquire(a) == (True, "a") and lease.acquire(b) == (False, "a")
    assert lease.acquire(b, force=True) == (False, "a")  # operators cannot force
    assert not lease.release(b) and lease.current() == "a"
    time.sleep(0.08)
    assert lease.current() is None and lease.acquire(b) == (True, "b")
    assert lease.acquire(root, force=True) == (True, "r") and lease.release(root)


def test_circle_csv_is_the_paper_circle_and_valid():
    up = from_csv(circle_csv())
    assert up.frame == "world" and up.trajectory is up.world
    tr = up.world
    r = np.hypot(tr.position[:, 0], tr.position[:, 1])
    assert (
        np.allclose(r, 0.04) and np.allclose(tr.position[:, 2], 0.12) and tr.duration == pytest.approx(30.0)
    )
    p = preview(tr)
    assert p["points"] == 601 and len(p["position"]) <= 200
    assert p["max_speed_m_s"] == pytest.approx(2 * math.pi * 0.04 / 30, rel=1e-3)


def test_tip_relative_upload_is_checked_at_the_tip_and_kept_relative():
    rel = circle_csv(center=(-0.04, 0.0, 0.0))  # starts at the tip, a 4 cm circle around the point 4 cm to -x
    tip = [0.04, 0.0, 0.12]
    for up in (from_csv("# frame: tip\n" + rel, tip=tip), from_csv(rel, frame="tip", tip=tip)):
        assert up.frame == "tip" and np.allclose(up.trajectory.position[0], 0.0, atol=1e-9)
        assert np.allclose(up.world.position[0], tip) and np.allclose(np.hypot(*up.world.position[:, :2].T), 0.04)
    p = preview(up.world, up.frame, tip)
    assert p["frame"] == "tip" and p["anchor_m"] == tip and p["bbox_max_m"][2] == pytest.approx(0.12)
    with pytest.raises(ValidationError, match=r"outside workspace \[0.1, 0.2\] m \(tip-relative: the tip is at"):
        from_csv(rel, frame="tip", tip=[0.04, 0.0, 0.25])  # the tip above the workspace
    with pytest.raises(ValidationError, match="the tip position is not known yet"):
        from_csv(rel, frame="tip", tip=None)
    with pytest.raises(ValidationError, match="query parameter says 'world', the upload itself says 'tip'"):
        from_json({"t": [0.0], "position": [[0, 0, 0]], "frame": "tip"}, frame="world", tip=tip)
    with pytest.raises(ValidationError) as e:  # a world circle at z = 0: the refusal names the z range
        from_csv(circle_csv(center=(0.0, 0.0, 0.0)))
    assert e.value.field == "position[0].z" and "z = 0.0000 m outside workspace [0.1, 0.2] m" in e.value.reason


@pytest.mark.parametrize(
    "body,field",
    [
        ({"t": [0], "position": [[0, 0, "a"]]}, "position[0][2]"),
        ({"t": [True], "position": [[0, 0, 0.12]]}, "t[0]"),
        ([1, 2], "body"),
        ({"position": []}, "t"),
    ],
)
def test_json_trajectory_errors_name_the_field(body, field):
    with pytest.raises(ValidationError) as e:
        from_json(body)
    assert e.value.field == field


def test_pose_to_viser_matches_dq():
    rng = np.random.default_rng(0)
    r = rng.normal(size=4)
    r /= np.linalg.norm(r)
    t = np.array([0.1, -0.2, 0.3])
    x = dq.from_rt(r, t)
    wxyz, pos = pose_to_viser(x)
    assert np.allclose(pos, t) and (np.allclose(wxyz, r) or np.allclose(wxyz, -r))
    W, P = pose_to_viser(np.stack([x, x]))
    assert W.shape == (2, 4) and P.shape == (2, 3)


def test_quat_from_z_rotates_z_onto_v():
    for v in ([0, 0, 1], [1, 0, 0], [0.3, -0.4, 0.5], [0, 0, -1]):
        v = np.asarray(v, float) / np.linalg.norm(v)
        q = quat_from_z(v)
        R = dq.rotation_matrix(q)
        assert np.allclose(R @ [0, 0, 1], v, atol=1e-9)


def test_schematic_frames_put_the_drill_on_the_tip():
    P, rots = schematic_frames(np.array([0.04, 0, 0.12]), np.array([0.04, 0, 0.12]))
    assert P.shape == (20, 3) and np.allclose(P[9], [0.04, 0, 0.12])
    assert np.linalg.norm(P[19] - P[9]) == pytest.approx(0.405)


def test_store_decodes_lazily_and_counts_bad_samples():
    st = StateStore()
    s = State(t=1.0, q=[0.0] * 16, q_dot=[0.0] * 16, tip_pixel_est=[3.0, 4.0])
    st.put("state", s.to_json().encode())
    got = st.get("state")
    assert got.t == 1.0 and got.tip_pixel_est == [3.0, 4.0] and st.get("state") is got
    st.put("frames", Frames(1.0, [[1, 0, 0, 0, 0, 0, 0, 0]] * 20).to_json().encode())
    assert st.get("frames").frames_est[0][0] == 1.0 and st.get("frames").frames_true is None
    st.put("state", b'{"schema":"fovcam.state","version":1}')
    assert st.get("state") is None and st.decode_errors == 1
    assert st.age("state") < 1.0 and st.age("tip") is None


def test_state_optional_console_fields_validate():
    d = State(t=0.0, q=[0.0] * 16, q_dot=[0.0] * 16).to_dict()
    assert State.from_json(dict(d)).tip_pixel_true is None
    f = Frames(0.0, [[1, 0, 0, 0, 0, 0, 0, 0]] * 20).to_dict()
    f["frames_true"] = [[1, 0, 0, 0, 0, 0, 0, 0]] * 19
    with pytest.raises(ValidationError, match="20 rows"):
        Frames.from_json(dict(f))
    d["tip_pixel_est"] = [1.0, float("nan")]
    with pytest.raises(ValidationError, match=r"tip_pixel_est\[1\]"):
        State.from_json(dict(d))


def listening_tcp_ports() -> set[int]:
    """TCP ports this process listens on (its socket fds matched against /proc/net/tcp{,6})."""
    import os

    inodes = set()
    for fd in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    ports = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in open(table).read().splitlines()[1:]:
            f = line.split()
            if f[3] == "0A" and f[9] in inodes:  # LISTEN
                ports.add(int(f[1].rsplit(":", 1)[1], 16))
    return ports


def test_scene_start_stop_no_tcp_port_and_socket_removed(capfd):
    import os
    import stat

    from server.scene import Scene
    from server.store import FrameHub

    before = listening_tcp_ports()
    sc = Scene(StateStore(), FrameHub(), rate_hz=10, only_when_watched=False)
    assert listening_tcp_ports() == before and sc.get_port() is None  # viser opened no TCP port
    assert stat.S_ISSOCK(os.stat(sc.socket_path).st_mode)
    assert stat.S_IMODE(os.stat(sc.socket_dir).st_mode) == 0o700
    st = StateStore()
    sc.store = st
    st.put(
        "state",
        State(
            t=0.5,
            q=[0.0] * 16,
            q_dot=[0.0] * 16,
            tip_position_true=[0.04, 0, 0.12],
            camera_pose=[1, 0, 0, 0, 0, 0.02, 0, 0.06],
            motion="running",
        )
        .to_json()
        .encode(),
    )
    deadline = time.monotonic() + 5
    while sc.updates == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert sc.updates > 0
    assert sc.server.request_share_url() is None  # share tunnel disabled
    sc.stop()
    assert not os.path.exists(sc.socket_dir)
    out, err = capfd.readouterr()
    assert err == "" and "viser.sock" not in out, (out, err)  # nothing printed about viser's address


def test_scene_uses_frames_and_shows_the_ghost():
    from server.scene import Scene
    from server.store import FrameHub

    st = StateStore()
    sc = Scene(st, FrameHub(), rate_hz=20, only_when_watched=False)
    try:
        P = np.linspace([0.3, 0, 0], [0.04, 0, 0.12], 20)
        frames = [dq.from_rt([1.0, 0, 0, 0], p).tolist() for p in P]
        est = [dq.from_rt([1.0, 0, 0, 0], p + [0.002, 0, 0]).tolist() for p in P]
        st.put(
            "state",
            State(t=1.0, q=[0.0] * 16, q_dot=[0.0] * 16, motion="running", tip_position_true=P[9].tolist())
            .to_json()
            .encode(),
        )
        st.put("frames", Frames(1.0, frames_est=est, frames_true=frames).to_json().encode())
        deadline = time.monotonic() + 5
        while not sc.ghost_visible and time.monotonic() < deadline:
            time.sleep(0.05)
        assert sc.ghost_visible
        assert np.allclose(sc.true.cam.position, P[19]) and np.allclose(
            sc.ghost.cam.position, P[19] + [0.002, 0, 0]
        )
        assert "schematic" not in sc._note_text
    finally:
        sc.stop()


def test_server_imports_only_the_wire_contract():
    """docs/architecture.md: the server imports the wire contract (controller.bus, command payloads in
    controller.runtime.commands), trajectory validation (controller.control.trajectory, numpy-only) and
    controller.kinematics.dq for pose conversion, controller.kinematics.camera and .distortion (numpy-only)
    for the camera facts, .stage (two constants) for the paper's work stage, and the file formats its pages read and write (controller.calibration on
    OpenCV, the rig's camera_info, camera view-limits and TOML readers, the tracker's COCO labels), never the
    control core."""
    import re
    from pathlib import Path

    allowed = re.compile(r"^controller(\.bus(\.\w+)?|\.kinematics(\.dq|\.camera|\.distortion|\.stage)?|\.runtime\.commands"
                         r"|\.control\.trajectory|\.calibration(\.\w+)?|\.rig\.(camera_info|camera_view|tables|work_area)|\.tracker\.coco)?$")
    root = Path(__file__).resolve().parents[2] / "server"
    for f in root.rglob("*.py"):
        for m in re.finditer(r"^\s*(?:from|import)\s+(controller[\w.]*)", f.read_text(), re.M):
            assert allowed.match(m.group(1)), (f.name, m.group(1))


def test_workspace_segments_outline_the_cylinder():
    from controller.control.trajectory import Workspace
    from server.scene_parts import workspace_segments

    ws = Workspace()
    s = workspace_segments(ws, n=48, posts=8)
    assert s.shape == (48 + 48 + 8, 2, 3)
    p = s.reshape(-1, 3)
    assert np.allclose(np.hypot(p[:, 0], p[:, 1]), ws.radius_m)
    assert set(np.round(p[:, 2], 9)) == {ws.z_min_m, ws.z_max_m}
