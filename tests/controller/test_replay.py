"""``fovcam runs replay``: a recorded run published on the bus as its controller did. The metrics
computed from the replayed ``state`` messages equal the recorded run's (``fovcam runs show``), the
3D-view frames are the recorded model's, and every command to the replaying system is refused
with a reason naming the replay."""

import json
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import zenoh

from controller.bus.keys import Keys
from controller.bus.messages import FRAMES_HZ
from controller.bus.session import open_session, request
from controller.control.fov_metrics import RowMetrics
from controller.experiment.run import ExperimentConfig, run_experiment
from controller.foxglove.view import VIEW_EVERY
from controller.kinematics.model import evaluate_model
from controller.replay.timeline import TOPICS, build_timeline
from controller.runtime.commands import payload
from controller.runtime.core import model_frames
from controller.runtime.recording import Recorder, read_run
from controller.sim.setup import sim_setup
from tests.controller.zenoh_util import bus, endpoint  # noqa: F401 (fixtures)

DURATION = 4.0  # s, 1000 ticks
METRICS = ("ticks", "duration_ratio", "max_deviation_deg", "estimated_fov_kept", "qp_failures",
           "overruns", "collisions")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs")
    rec = Recorder(d, run_id="exp", metadata={"controller": "adaptive", "rate_hz": 250.0})
    run_experiment(ExperimentConfig(controller="adaptive", duration=DURATION, seed=3, keep_series=False), recorder=rec)
    return d


def _show(d) -> dict:
    out = subprocess.run([sys.executable, "-m", "controller.cli", "runs", "--dir", str(d), "show", "exp", "--json"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)["metrics"]


def test_timeline_rebuilds_states_and_world_frames(recorded):
    run = read_run(recorded / "exp.mcap", topics=TOPICS)
    tl = build_timeline(run)
    states = [s.msg for s in tl.samples if s.key == "state"]
    assert len(states) == DURATION * 250 and [s.tick for s in states[:3]] == [0, 1, 2]
    assert tl.mode == "adaptive" and states[-1].t == pytest.approx(DURATION - 0.004)
    frames = [s.msg for s in tl.samples if s.key == "frames"]
    assert len(frames) == DURATION * FRAMES_HZ // VIEW_EVERY  # the recorded view: every 3rd frame refresh
    # the composed /tf tree gives back the model's own world poses (the console's frames)
    setup = sim_setup(3, "typical")
    f = frames[0]
    true = model_frames(evaluate_model(setup.platform, np.array(states[0].q), setup.a_true))
    assert np.allclose(np.abs(np.array(f.frames_true)), np.abs(true), atol=1e-9)  # ±: one rotation, two quaternions
    by_key = {k: [s.msg for s in tl.samples if s.key == k] for k in ("tip", "params")}
    assert len(by_key["tip"]) == run.counts["/tracker"] > 100 and len(by_key["params"]) == run.counts["/params"]
    assert all(len(p.a_hat) == 88 for p in by_key["params"]) and by_key["params"][-1].error is not None


def test_timeline_camera_frames_carry_the_recorded_image_size(tmp_path):
    from controller.bus.messages import parse_camera_attachment
    from controller.runtime.run_writer import write_tick

    setup = sim_setup(0, "typical")
    frames = model_frames(evaluate_model(setup.platform, np.zeros(16), setup.a_true))
    rec = Recorder(tmp_path, run_id="cam")
    for k in range(50):
        t = 0.04 * k
        rec.image(t, bytes([0xFF, 0xD8, k, 0xFF, 0xD9]), 640, 360)
        write_tick(rec, k, t, np.zeros(16), np.zeros(16), {"in_fov": True}, frames_est=frames)
    rec.finish()
    cams = [s for s in build_timeline(read_run(rec.path, topics=TOPICS)).samples if s.key == "camera"]
    assert [c.msg[2] for c in cams] == list(range(50))  # every JPEG, in order
    a = [parse_camera_attachment(c.attachment) for c in cams]
    assert [x["seq"] for x in a] == list(range(50)) and {(x["width"], x["height"]) for x in a} == {(640, 360)}
    assert a[10]["t_sim"] == pytest.approx(0.4)


def test_replay_round_trip_metrics_and_refused_commands(recorded, endpoint, bus):  # noqa: F811
    keys = Keys("replay1")
    p = subprocess.Popen([sys.executable, "-m", "controller.cli", "runs", "--dir", str(recorded), "replay", "exp",
                          "--system", "replay1", "--speed", "5", "--loop", "--endpoint", endpoint],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=dict(os.environ))
    s = open_session(listen=False, endpoint=endpoint, role="console")
    lock, alive = threading.Lock(), threading.Event()
    states: list[dict] = []
    other: dict[str, int] = {}

    def on_state(x):
        with lock:
            states.append(json.loads(x.payload.to_bytes()))

    def count(name):
        def cb(_):
            with lock:
                other[name] = other.get(name, 0) + 1
        return cb

    subs = [s.declare_subscriber(keys.state, on_state),
            *(s.declare_subscriber(getattr(keys, k), count(k)) for k in ("frames", "tip", "params", "setup")),
            s.liveliness().declare_subscriber(keys.alive, lambda x: x.kind == zenoh.SampleKind.PUT and alive.set(),
                                              history=True)]
    try:
        assert alive.wait(30), p.stderr.read1().decode() if p.poll() is not None else "no alive token"
        # one whole pass of the loop: from the first tick 0 seen to the next one
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            with lock:
                starts = [i for i, m in enumerate(states) if m["tick"] == 0]
            if len(starts) >= 2:
                break
            time.sleep(0.1)
        assert len(starts) >= 2, (len(states), p.poll())
        one_pass = states[starts[0]:starts[1]]
        reply = request(s, keys.cmd("estop"), payload("estop"), timeout_s=5)
        lease = request(s, keys.cmd("lease"), payload("lease", action="acquire"), timeout_s=5)
    finally:
        for sub in subs:
            sub.undeclare()
        s.close()
        p.terminate()
        p.wait(timeout=20)
    assert p.returncode == 0
    assert [m["tick"] for m in one_pass] == list(range(int(DURATION * 250)))  # every state, in order
    m = RowMetrics()
    for st in one_pass:
        m.update(st)
    replayed, recorded_metrics = m.result(), _show(recorded)
    for key in METRICS:
        assert replayed[key] == pytest.approx(recorded_metrics[key], abs=1e-12), key
    # the experiment's duration is the configured one; the states span it less one tick
    assert replayed["duration_s"] + 1 / 250 == pytest.approx(recorded_metrics["duration_s"], abs=1e-9)
    # the subscribers saw at least the one whole pass above: its 40 recorded view frames (every 3rd of the
    # 30 Hz refreshes), 4 s of 32 Hz tips and the updates they carried (a loaded host may show no more)
    assert other["frames"] >= DURATION * FRAMES_HZ // VIEW_EVERY and other["tip"] >= 100
    assert other["params"] >= 100 and other["setup"] >= 1
    for r in (reply, lease):
        assert not r.accepted and "replay of run 'exp'" in r.reason and "replay1" in r.reason


@pytest.mark.parametrize("argv, message", [
    (["--speed", "0"], "--speed must be in (0, 100], got 0"),
    (["--speed", "nan"], "--speed must be in (0, 100], got nan"),
    (["--from", "4"], "--from must be in [0, 3.996) s (the run's length), got 4"),
    (["--system", "a/b"], "--system: system name 'a/b' must match"),
])
def test_bad_options_one_line_exit_2(recorded, argv, message):
    out = subprocess.run([sys.executable, "-m", "controller.cli", "runs", "--dir", str(recorded), "replay", "exp",
                          *argv], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and out.stderr.startswith(f"fovcam runs replay: {message}"), out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_unknown_run_one_line_exit_2(recorded):
    out = subprocess.run([sys.executable, "-m", "controller.cli", "runs", "--dir", str(recorded), "replay", "nope"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and out.stderr.strip() == f"fovcam runs replay: run 'nope' not found in {recorded}"
