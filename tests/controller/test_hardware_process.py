"""``fovcam controller --rig FILE`` (hardware mode, ROS 2 driver) as a process on an authenticated bus over
TCP loopback, with a fake robot joined as role ``robot`` publishing CDR JointStates at 250 Hz."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from controller.bus.keys import Keys
from controller.bus.session import open_session, request
from controller.control.trajectory import circle
from controller.hardware.ros2 import default_branches
from controller.runtime.commands import payload
from tests.controller.fake_robot import FakeRobot
from tests.controller.zenoh_util import bus, endpoint, take_lease  # noqa: F401 (fixtures)
from tests.rig.test_rig_driver import SIM, ros2_driver
from tests.rig.test_rig_file import _edit, rig_dir  # noqa: F401 (fixture)

KEYS = Keys("sim")
BRANCHES = [(b.name, b.joints, b.state_key, b.command_key) for b in default_branches()]


@pytest.fixture
def hw_rig(rig_dir):
    path = rig_dir / "hw.toml"
    path.write_text((rig_dir / "paper.toml").read_text())
    _edit(path, (SIM, ros2_driver()))
    return path


def start_controller(rig, endpoint, tmp_path, *extra):
    env = dict(os.environ, FOVCAM_RUNS_DIR=str(tmp_path / "runs"))
    return subprocess.Popen([sys.executable, "-m", "controller.cli", "controller", "--rig", str(rig), "--endpoint",
                             endpoint, "--record", "off", "--rt-priority", "0", *extra], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def stop(p):
    if p.poll() is None:
        p.terminate()
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(10)


def open_robot(endpoint, timeout_s=60.0):
    """The fake robot bridge's session (role robot), once the controller listens."""
    deadline = time.monotonic() + timeout_s
    while True:
        s = open_session(listen=False, endpoint=endpoint, role="robot")
        if s.info.peers_zid():
            return s
        s.close()
        if time.monotonic() > deadline:
            raise TimeoutError("the controller never listened")
        time.sleep(0.05)


def test_no_robot_exits_2_with_one_line(hw_rig, endpoint, bus, tmp_path):
    p = start_controller(hw_rig, endpoint, tmp_path)
    try:
        err = p.communicate(timeout=120)[1]
    finally:
        stop(p)
    assert p.returncode == 2, err
    lines = err.strip().splitlines()
    assert lines[-1] == ("fovcam controller: start-up check: no JointState on r1/joint_states, r2/joint_states "
                         "within 2 s (is the robot's zenoh-bridge-ros2dds up and joined with the bus's robot "
                         "credentials?)"), err
    assert "Traceback" not in err


def test_hardware_mode_needs_a_ros2_rig(rig_dir, endpoint, bus, tmp_path):
    p = start_controller(rig_dir / "paper.toml", endpoint, tmp_path)
    err = p.communicate(timeout=120)[1]
    assert p.returncode == 2 and "driver.kind: = 'sim': the hardware mode needs kind = \"ros2\"" in err, err
    assert "Traceback" not in err


def test_hardware_controller_watchdog_end_to_end(hw_rig, endpoint, bus, tmp_path):
    from controller.sim.world import SimWorld

    q0 = SimWorld(0, "none", rig=hw_rig).q0  # the sim start pose: the tip on the circle, inside the workspace
    p = start_controller(hw_rig, endpoint, tmp_path, "--duration", "90")
    robot_session = console = robot = None
    try:
        robot_session = open_robot(endpoint)
        robot = FakeRobot(robot_session, BRANCHES, q0)
        console = open_session(listen=False, endpoint=endpoint, role="console")
        events, states, setups = [], [], []
        subs = [console.declare_subscriber(KEYS.events, lambda s: events.append(json.loads(s.payload.to_bytes()))),
                console.declare_subscriber(KEYS.state, lambda s: states.append(json.loads(s.payload.to_bytes()))),
                console.declare_subscriber(KEYS.setup, lambda s: setups.append(json.loads(s.payload.to_bytes())))]
        # another role may not subscribe to the robot's keys through the controller, nor command the robot
        viewer = open_session(listen=False, endpoint=endpoint, role="viewer")
        spy = []
        subs.append(viewer.declare_subscriber("*/**", lambda s: spy.append(str(s.key_expr))))
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (states and setups):
            assert p.poll() is None, p.stderr.read()
            time.sleep(0.05)
        assert states and setups, "no state / setup from the controller"
        assert setups[-1]["driver"] == "ros2" and setups[-1]["camera"] == "none" and setups[-1]["rig"] == "hw"
        assert np.allclose(states[-1]["q"], q0, atol=1e-3)
        sender = take_lease(console)
        traj = {k: v for k, v in circle(center=(0.0, 0.0, 0.12)).to_payload().items() if k not in ("schema", "version")}
        assert request(console, KEYS.cmd("load_trajectory"), payload("load_trajectory", sender=sender, **traj)).accepted
        r = request(console, KEYS.cmd("start"), payload("start", sender=sender))
        assert r.accepted, (r, events)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not any(np.any(c[2]) for c in robot.commands_since(0)):
            time.sleep(0.02)
        assert any(np.any(c[2]) for c in robot.commands_since(0)), "the controller never moved the robot"
        time.sleep(0.5)
        assert states[-1]["motion"] == "running" and not [e for e in events if e["kind"] == "driver"]
        for _ in range(10):  # a console's put on the command keys is dropped by the controller's ACL
            console.put("r1/forward_velocity_controller/commands", b"\x00\x01\x00\x00forged")
        t_last = robot.pause()
        time.sleep(0.5)
        after = robot.commands_since(t_last)
        zero_at = next(t for t, _, d in after if not np.any(d) and all(not np.any(d2) for t2, _, d2 in after if t2 >= t))
        latency = zero_at - t_last
        print(f"[process] last JointState -> zero command at the robot: {1e3 * latency:.1f} ms")
        assert latency < 0.100, latency
        faults = [e for e in events if e["kind"] == "driver"]
        assert len(faults) == 1 and faults[0]["level"] == "fault", events
        robot.resume()
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline and not [e for e in events if e["kind"] == "driver_recovered"]:
            time.sleep(0.02)
        assert [e for e in events if e["kind"] == "driver_recovered"], events
        time.sleep(0.3)
        assert states[-1]["motion"] == "stopped" and states[-1]["estop"] is True
        assert not [k for k in spy if not k.startswith("fovcam/")], spy  # no robot key reached the viewer
        assert p.poll() is None
        for s in subs:
            s.undeclare()
    finally:
        stop(p)
        if robot is not None:
            robot.close()
        for s in (console, robot_session, locals().get("viewer")):
            if s is not None:
                s.close()
    assert not any(b"forged" in d.tobytes() for _, _, d in robot.commands), "a console commanded the robot"
