"""``fovcam controller --sim`` as a separate process, observed over real Zenoh on loopback."""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import zenoh

from controller.bus.keys import Keys
from controller.bus.messages import FRAMES_HZ, Frames, State, parse_camera_attachment
from controller.bus.session import open_session, request
from controller.control.trajectory import circle
from controller.runtime.commands import payload
from controller.runtime.recording import read_run
from tests.controller.zenoh_util import bus, endpoint, take_lease  # noqa: F401 (fixtures)


@pytest.fixture
def controller_proc(endpoint, bus, tmp_path):
    env = dict(os.environ, FOVCAM_RUNS_DIR=str(tmp_path / "runs"))
    p = subprocess.Popen([sys.executable, "-m", "controller.cli", "controller", "--sim", "--duration", "40",
                          "--endpoint", endpoint], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    yield p
    if p.poll() is None:
        p.kill()
    p.wait(timeout=10)


def test_controller_process_end_to_end(controller_proc, endpoint, tmp_path):
    keys = Keys("sim")
    s = open_session(listen=False, endpoint=endpoint, role="console")
    alive: list[tuple[float, str]] = []
    alive_put = threading.Event()

    def on_alive(sample):
        alive.append((time.monotonic(), "PUT" if sample.kind == zenoh.SampleKind.PUT else "DELETE"))
        if sample.kind == zenoh.SampleKind.PUT:
            alive_put.set()

    lsub = s.liveliness().declare_subscriber(keys.alive, on_alive, history=True)
    lock = threading.Lock()
    states: list[tuple[float, bytes]] = []
    frames: list[tuple[float, bytes, bytes]] = []

    def on_state(x):
        with lock:
            states.append((time.monotonic(), x.payload.to_bytes()))

    def on_jpeg(x):
        with lock:
            frames.append((time.monotonic(), x.payload.to_bytes(), x.attachment.to_bytes()))

    params: list[float] = []
    events: list[dict] = []
    poses: list[tuple[float, bytes]] = []  # the frames key (3D view poses)
    subs = [s.declare_subscriber(keys.state, on_state), s.declare_subscriber(keys.camera_jpeg, on_jpeg),
            s.declare_subscriber(keys.frames, lambda x: poses.append((time.monotonic(), x.payload.to_bytes()))),
            s.declare_subscriber(keys.params, lambda x: params.append(time.monotonic())),
            s.declare_subscriber(keys.events, lambda x: events.append(json.loads(x.payload.to_bytes())))]
    try:
        assert alive_put.wait(30), controller_proc.stderr.read1().decode() if controller_proc.poll() else "no token"
        time.sleep(0.5)
        with lock:
            n0s, n0f = len(states), len(frames)
        t0 = time.monotonic()
        time.sleep(2.0)
        with lock:
            n1s, n1f = len(states), len(frames)
        dt = time.monotonic() - t0
        state_hz, cam_hz = (n1s - n0s) / dt, (n1f - n0f) / dt
        assert state_hz >= 100, state_hz
        assert cam_hz >= 30, cam_hz
        params_hz = sum(t0 <= t <= t0 + dt for t in params) / dt
        assert 8 <= params_hz <= 12, params_hz
        st = State.from_json(states[-1][1])
        assert len(st.q) == 16 and st.motion == "idle"
        # frame poses on their own key at ≤ 30 Hz, not in state (which stays small: was 8.5 kB with them)
        frames_hz = sum(t0 <= t <= t0 + dt for t, _ in poses) / dt
        assert 15 <= frames_hz <= FRAMES_HZ + 1, frames_hz
        fr = Frames.from_json(poses[-1][1])
        assert len(fr.frames_est) == 20 and fr.frames_true is not None
        assert not any(k.startswith("frames") for k in json.loads(states[-1][1]))
        assert len(states[-1][1]) < 2500, len(states[-1][1])
        _, jpeg, att = frames[-1]
        meta = parse_camera_attachment(att)
        assert jpeg[:2] == b"\xff\xd8" and {"seq", "t_sim", "t_wall", "width", "height"} <= set(meta)

        # command round trips, good and bad, from the lease holder
        me = take_lease(s)
        r = request(s, keys.cmd("load_trajectory"), {**circle().to_payload(), "sender": me}, timeout_s=5)
        assert r.accepted and r.data["points"] == len(circle())
        assert request(s, keys.cmd("start"), payload("start", sender=me)).accepted
        time.sleep(0.5)
        with lock:
            q_before = State.from_json(states[-1][1]).q
            mode_before = State.from_json(states[-1][1]).mode
        bad = {"start": (b"{oops", "payload"),
               "mode": (json.dumps({"schema": "fovcam.cmd.mode", "version": 9, "mode": "adaptive", "sender": me}),
                        "version"),
               "teleop": (f'{{"schema":"fovcam.cmd.teleop","version":1,"linear":[NaN,0,0],"sender":{json.dumps(me)}}}', "linear[0]"),
               "load_trajectory": (json.dumps(payload("load_trajectory", t=[0, 1], sender=me,
                                                      position=[[0, 0, 0.15], [0, 0, 0.5]])), "position[1]"),
               "bogus": (json.dumps(payload("bogus")), "command")}
        for name, (pl, field) in bad.items():
            r = request(s, keys.cmd(name), pl, timeout_s=5)
            assert not r.accepted and r.reason.startswith(field), (name, r)
        r = request(s, keys.cmd("mode"), payload("mode", mode="hyper", sender=me))
        assert not r.accepted and "mode" in r.reason
        with lock:
            st = State.from_json(states[-1][1])
        assert st.motion == "running" and st.mode == mode_before  # rejected commands changed nothing
        assert np.linalg.norm(np.subtract(st.q, q_before)) > 0  # and the motion went on

        # e-stop over the bus: the next published states carry estop and zero velocity
        assert request(s, keys.cmd("estop"), payload("estop")).accepted
        time.sleep(0.2)
        with lock:
            st = State.from_json(states[-1][1])
        assert st.estop and st.motion == "stopped" and np.all(np.array(st.q_dot) == 0)
        seqs = [e["seq"] for e in events]
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), seqs  # no gaps
        assert {"trajectory_loaded", "motion", "estop"} <= {e["kind"] for e in events}

        # kill -9: the liveliness token disappears within 1 s
        t_kill = time.monotonic()
        controller_proc.send_signal(signal.SIGKILL)
        deadline = t_kill + 3
        while time.monotonic() < deadline and not any(k == "DELETE" for _, k in alive):
            time.sleep(0.005)
        deletes = [t for t, k in alive if k == "DELETE"]
        assert deletes and deletes[0] - t_kill < 1.0, alive
    finally:
        for x in subs:
            x.undeclare()
        lsub.undeclare()
        s.close()
    # the trajectory run was recorded; e-stop closed it properly
    files = list((tmp_path / "runs").glob("*.mcap"))
    assert len(files) == 1
    run = read_run(files[0], keep=False)
    assert run.complete and run.counts["/joint_states"] > 50 and "metrics" in run.metadata
