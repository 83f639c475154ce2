"""Hardware mode, in process: the start-up checks (pure functions) and the robot watchdog of the loop
against a fake robot publishing CDR JointStates at 250 Hz over Zenoh (peer sessions on loopback)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from controller.control.trajectory import circle
from controller.hardware.cdr import JointStateMsg
from controller.hardware.interface import DriverError, JointState
from controller.hardware.ros2 import Ros2Driver, default_branches
from controller.hardware.startup import StartupError, check_joint_state, wait_for_states
from controller.runtime.commands import payload
from controller.runtime.loop import ControlLoop
from controller.runtime.watchdog import RobotWatchdog
from tests.controller.fake_robot import FakeRobot
from tests.controller.zenoh_util import endpoint, zenoh_pair  # noqa: F401 (fixtures)
from tests.doubles import StubCore, stepping

NAMES = [f"j{i}" for i in range(1, 4)]
LO, HI = np.array([-1.0, -0.1, -2.0]), np.array([1.0, 0.1, 2.0])
PRISMATIC = [False, True, False]


def js(names=NAMES, pos=(0.0, 0.0, 0.0), vel=()):
    return JointStateMsg(1, 0, "", list(names), np.array(pos, float), np.array(vel, float))


# ---------------------------------------------------------------- start-up checks
def test_check_joint_state_reorders_by_name():
    q = check_joint_state("r1/joint_states", js(["j3", "j1", "j2"], (0.5, 0.25, 0.05)), NAMES, LO, HI, PRISMATIC)
    assert q.tolist() == [0.25, 0.05, 0.5]


@pytest.mark.parametrize("msg, what", [
    (js(["j1", "j2"], (0, 0)), "joint names differ from the rig's: missing ['j3']"),
    (js(["j1", "j2", "j3", "x"], (0, 0, 0, 0)), "extra ['x']"),
    (js(["j1", "j2", "x"], (0, 0, 0)), "missing ['j3']; extra ['x']"),
    (js(["j1", "j2", "j3", "j3"], (0, 0, 0, 0)), "has 4 joint names, the rig 3 (repeated: ['j3'])"),
    (js(NAMES, (0, 0)), "has 2 positions for 3 joint names"),
    (js(NAMES, (0, 0, 0), (1, 2)), "has 2 velocities for 3 joint names"),
    (js(NAMES, (0, 0.2, 0)), "joint 'j2' = 0.2 m is above its limit q_max = 0.1 m"),
    (js(NAMES, (-1.5, 0, 0)), "joint 'j1' = -1.5 rad is below its limit q_min = -1 rad"),
    (js(NAMES, (0, 0, np.nan)), "joint 'j3' = nan is not a finite position"),
])
def test_check_joint_state_refuses(msg, what):
    with pytest.raises(StartupError) as e:
        check_joint_state("r1/joint_states", msg, NAMES, LO, HI, PRISMATIC)
    assert str(e.value).startswith("r1/joint_states: ") and what in str(e.value) and "\n" not in str(e.value)


def test_wait_for_states_names_the_silent_branch():
    t0 = time.monotonic()
    with pytest.raises(StartupError, match=r"^no JointState on r2/joint_states within 0.2 s"):
        wait_for_states(lambda: {"r1": js()}, {"r1": "r1/joint_states", "r2": "r2/joint_states"}, timeout_s=0.2)
    assert 0.2 <= time.monotonic() - t0 < 1.0
    assert wait_for_states(lambda: {"r1": js(), "r2": js()}, {"r1": "a", "r2": "b"})["r2"].name == NAMES


# ---------------------------------------------------------------- the watchdog rule
class FlakyDriver:
    """A 16-joint driver whose ``read`` raises DriverError while ``down``."""

    n = 16

    def __init__(self, down: bool = False):
        self.down, self.sent = down, []

    def read(self):
        if self.down:
            raise DriverError("JointState on r1/joint_states is 0.060 s old (limit 0.05 s)")
        return JointState(time.monotonic(), np.zeros(self.n), np.zeros(self.n))

    def command(self, q_dot):
        self.sent.append(np.array(q_dot))

    def close(self):
        pass


def test_watchdog_does_not_latch_before_the_first_state():
    drv = FlakyDriver(down=True)
    loop = ControlLoop(StubCore(), drv, record=None)
    for _ in range(300):
        loop.step()
    assert [e.kind for e in loop.events] == ["driver"] and loop.events[0].level == "warning"
    assert not loop.supervisor.estop and not np.any(drv.sent[-1])
    drv.down = False
    loop.step()
    assert loop.events[-1].kind == "driver_recovered" and "estop_reset" not in loop.events[-1].message


def test_watchdog_unit_rule():
    w = RobotWatchdog()
    assert w.good(0.0) is None and w.armed
    ev, latch = w.lost(1.0, DriverError("x"))
    assert ev.kind == "driver" and ev.level == "fault" and latch
    assert w.lost(1.1, DriverError("x")) == (None, False) and w.down
    ev = w.good(1.5)
    assert ev.kind == "driver_recovered" and "0.500 s" in ev.message and not w.down and w.episodes == 1


# ---------------------------------------------------------------- fake robot at 250 Hz
def cmd(loop, name, **fields):
    return loop.handle_command(name, payload(name, **fields))


def test_stale_joint_states_zero_the_command_stop_the_motion(zenoh_pair):
    ctrl_session, robot_session = zenoh_pair
    branches = default_branches()
    robot = FakeRobot(robot_session, [(b.name, b.joints, b.state_key, b.command_key) for b in branches], np.zeros(16))
    drv = Ros2Driver(ctrl_session, branches, stale_s=0.05)
    loop = ControlLoop(StubCore(), drv, record=None)
    try:
        wait_for_states(drv.latest_messages, {b.name: b.state_key for b in branches}, 5.0)
        with stepping(loop, 0.004):
            assert cmd(loop, "load_trajectory", **circle(center=(0.0, 0.0, 0.15)).to_payload()).accepted
            assert cmd(loop, "start").accepted
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline and not any(np.any(c[2]) for c in robot.commands_since(0)):
                time.sleep(0.01)
            assert loop.motion.status == "running" and any(np.any(c[2]) for c in robot.commands_since(0))
            assert not [e for e in loop.events if e.kind == "driver"]  # no false alarm while states flow
            t_last = robot.pause()
            time.sleep(0.3)
            after = robot.commands_since(t_last)
            zero_at = next(t for t, _, d in after if not np.any(d) and
                           all(not np.any(d2) for t2, _, d2 in after if t2 >= t))
            latency = zero_at - t_last
            print(f"last JointState -> zero command received: {1e3 * latency:.1f} ms")
            assert latency < 0.100, latency
            faults = [e for e in loop.events if e.kind == "driver"]
            assert len(faults) == 1 and faults[0].level == "fault", list(loop.events)
            assert loop.motion.status == "stopped" and loop.supervisor.estop
            assert not cmd(loop, "estop_reset").accepted  # still stale
            assert not cmd(loop, "start").accepted
            robot.resume()
            deadline = time.monotonic() + 2
            while time.monotonic() < deadline and loop.events[-1].kind != "driver_recovered":
                time.sleep(0.01)
            assert loop.events[-1].kind == "driver_recovered", list(loop.events)
            t_back = time.monotonic()
            time.sleep(0.1)
            assert loop.motion.status == "stopped"  # no resume by itself
            assert all(not np.any(d) for _, _, d in robot.commands_since(t_back))
            assert cmd(loop, "estop_reset").accepted
            assert len([e for e in loop.events if e.kind == "driver"]) == 1
    finally:
        loop.close()
        robot.close()
