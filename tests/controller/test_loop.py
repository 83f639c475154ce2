"""The loop in-process (no Zenoh): e-stop, deadman, fault injection, rejected commands, a recorded run."""

import time

import numpy as np
import pytest

from controller.control.trajectory import circle
from controller.runtime.commands import payload
from controller.runtime.loop import ControlLoop
from controller.runtime.recording import read_run
from tests.doubles import IntegratorDriver, StubCore


def make(tmp_path, **kw):
    core = StubCore()
    drv = IntegratorDriver(16, dt=0.004)
    return ControlLoop(core, drv, rate_hz=250, runs_dir=tmp_path, **kw), core, drv


def cmd(loop, name, **fields):
    return loop.handle_command(name, payload(name, **fields))


def running_loop(tmp_path, **kw):
    loop, core, drv = make(tmp_path, **kw)
    assert cmd(loop, "load_trajectory", **{k: v for k, v in circle().to_payload().items()
                                           if k not in ("schema", "version")}).accepted
    assert cmd(loop, "start").accepted
    for _ in range(50):
        loop.step()
    assert np.linalg.norm(drv.q_dot) > 0
    return loop, core, drv


def test_estop_within_one_tick_and_latched(tmp_path):
    loop, core, drv = running_loop(tmp_path)
    r = cmd(loop, "estop")
    assert r.accepted
    loop.step()  # the very next tick commands zero
    assert np.all(drv.q_dot == 0)
    q = drv.q.copy()
    for name in ("start", "resume", "teleop"):
        extra = {"linear": [0.001, 0, 0]} if name == "teleop" else {}
        r = cmd(loop, name, **extra)
        assert not r.accepted and "estop" in r.reason
    for _ in range(25):
        loop.step()
        assert np.all(drv.q_dot == 0)
    assert np.allclose(drv.q, q) and loop.last_state.estop and loop.last_state.motion == "stopped"
    assert cmd(loop, "estop_reset").accepted
    loop.step()
    assert not loop.last_state.estop and np.all(drv.q_dot == 0)  # no automatic restart
    assert cmd(loop, "start").accepted
    loop.step()
    assert np.linalg.norm(drv.q_dot) > 0
    kinds = [e.kind for e in loop.events]
    assert "estop" in kinds and "estop_reset" in kinds
    seqs = [e.seq for e in loop.events]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    loop.close()


@pytest.mark.parametrize("fail", ["nan", "qp_failed", "raise"])
def test_core_failure_never_yields_nan(tmp_path, fail):
    loop, core, drv = running_loop(tmp_path)
    drv.keep_commands = True
    core.fail = fail
    for _ in range(20):
        loop.step()
    assert all(np.all(np.isfinite(c)) and np.all(c == 0) for c in drv.commands)
    faults = [e for e in loop.events if e.kind == "qp_failed"]
    assert len(faults) == 1 and faults[0].level == "fault"
    assert loop.last_state.qp_failures == 20
    core.fail = None
    loop.step()
    assert np.linalg.norm(drv.q_dot) > 0
    loop.close()


def test_malformed_commands_rejected_state_unchanged(tmp_path):
    loop, core, drv = running_loop(tmp_path)
    traj, status, mode = loop.motion.trajectory, loop.motion.status, loop.mode
    bad = [
        ("start", "{bad json", "payload"),
        ("mode", '{"schema":"fovcam.cmd.mode","version":2,"mode":"adaptive"}', "version"),
        ("teleop", '{"schema":"fovcam.cmd.teleop","version":1,"linear":[NaN,0,0]}', "linear[0]"),
        ("load_trajectory", payload("load_trajectory", t=[0, 1], position=[[0, 0, 0.15], [0.5, 0, 0.15]]),
         "position[1]"),
        ("load_trajectory", payload("load_trajectory", t=[0, 0.1], position=[[0, 0, 0.15], [0.01, 0, 0.15]]),
         "position[1]"),
        ("mode", payload("mode", mode="warp"), "mode"),
        ("launch", payload("launch"), "command"),
        ("load_trajectory", circle().to_payload(), "motion"),  # valid, but a trajectory is running
        ("teleop", payload("teleop", linear=[0.001, 0, 0]), "motion"),
    ]
    for name, pl, field in bad:
        r = loop.handle_command(name, pl)
        assert not r.accepted and r.reason.startswith(field), (name, r.reason)
    assert loop.inbox.empty()
    loop.step()
    assert loop.motion.trajectory is traj and loop.motion.status == status and loop.mode == mode
    loop.close()


def test_deadman_fires_within_100ms_plus_one_tick(tmp_path):
    loop, core, drv = make(tmp_path, record=None)
    tick = 1 / 250
    r = cmd(loop, "teleop", linear=[0.002, 0, 0])
    assert r.accepted
    t_cmd = time.monotonic()
    stop_t = None
    import threading

    stop = threading.Event()
    th = threading.Thread(target=loop.run, kwargs={"duration_s": 0.4, "stop": stop})
    th.start()
    while th.is_alive():
        if stop_t is None and loop.tick > 2 and np.all(drv.q_dot == 0):
            stop_t = time.monotonic()
        time.sleep(0.0005)
    th.join()
    assert stop_t is not None
    dt = stop_t - t_cmd
    assert 0.100 - tick <= dt <= 0.100 + 2 * tick + 0.005, dt
    assert [e.kind for e in loop.events].count("deadman") == 1


def test_recorded_run_counts(tmp_path):
    loop, core, drv = make(tmp_path)
    tr = circle(duration=1.0)
    assert loop.handle_command("load_trajectory", tr.to_payload()).accepted
    assert cmd(loop, "start").accepted
    for _ in range(300):  # 1 s trajectory at 250 Hz finishes after 251 ticks
        loop.step()
    assert loop.recorder is None and loop.motion.status == "done"
    files = list(tmp_path.glob("*.mcap"))
    assert len(files) == 1
    from mcap.reader import make_reader

    with open(files[0], "rb") as f:  # the stock mcap reader (summary section) agrees
        summary = make_reader(f).get_summary()
    stock = {summary.channels[c].topic: k for c, k in summary.statistics.channel_message_counts.items()}
    run = read_run(files[0])
    assert run.complete and stock == run.counts
    n = run.counts["/joint_states"]
    assert abs(n - 251) <= 2, run.counts
    assert run.counts["/fov_metrics"] == n
    assert abs(run.counts["/tip/pose_est"] - n / 5) <= 2 and abs(run.counts["/loop"] - n / 25) <= 2
    m = run.metrics
    assert m["ticks"] == n and m["qp_failures"] == 0 and 0 <= m["duration_ratio"] <= 1
    assert "max_deviation_deg" in m and "estimated_fov_kept" in m and m["collisions"] == 0


class _Tip:
    def __init__(self):
        self.u, self.v, self.confidence, self.visible = 10.0, -5.0, 0.9, True


def test_tracker_results_gate_adaptation_and_are_recorded(tmp_path):
    from controller.sim.synthetic import FixedTracker

    tracker = FixedTracker()
    loop, core, drv = make(tmp_path, record="session")
    loop.tracker = tracker
    loop._open_recorder({"kind": "test"})
    assert cmd(loop, "mode", mode="adaptive").accepted
    for i in range(40):
        if i % 8 == 0:  # a new frame every 8 ticks (≈31 Hz), stamped on the loop clock
            tracker.result, tracker.frame_t = _Tip(), drv.t
        loop.step()
    assert core.measurements == 5  # each new frame used exactly once
    for _ in range(100):  # 0.4 s without a new frame
        loop.step()
    tracker.frame_t = drv.t - 0.3  # newer than the last one used, but 0.3 s > 0.25 s old
    loop.step()
    assert core.measurements == 5 and loop.supervisor.adaptation_paused["stale"] == 1
    path = loop.recorder.path
    loop.close()
    run = read_run(path)
    assert run.counts["/tracker"] == 6 and run.counts["/events"] >= 1


def test_teleop_in_camera_axes_turns_by_the_estimated_camera_rotation(tmp_path):
    from controller.kinematics import dq

    loop, core, drv = make(tmp_path, record=None)
    r = cmd(loop, "teleop", linear=[0.002, 0, 0], axes="camera")
    assert not r.accepted and "axes" in r.reason  # before the first tick: no camera pose yet
    loop.step()
    half = np.sqrt(0.5)
    loop.camera_pose_est = dq.from_rt(np.array([half, 0, 0, half]), np.zeros(3))  # camera turned 90° about z
    assert cmd(loop, "teleop", linear=[0.002, 0, 0], axes="camera").accepted
    loop.step()
    assert np.allclose(loop.supervisor._teleop_v, [0.0, 0.002, 0.0, 0, 0, 0], atol=1e-12)  # camera +x = world +y
    assert cmd(loop, "teleop", linear=[0.002, 0, 0]).accepted  # world axes: as given
    loop.step()
    assert np.allclose(loop.supervisor._teleop_v, [0.002, 0, 0, 0, 0, 0])
    assert not cmd(loop, "teleop", linear=[0.002, 0, 0], axes="image").accepted
    loop.close()
