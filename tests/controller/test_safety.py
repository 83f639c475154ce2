import numpy as np

from controller.runtime.safety import Supervisor


def sup(**kw):
    n = 4
    return Supervisor(np.full(n, -1.0), np.full(n, 1.0), np.full(n, 0.5), 0.004, **kw)


def test_estop_latches_until_reset():
    s = sup()
    s.trigger_estop()
    for _ in range(3):
        v, _ = s.filter(np.zeros(4), np.full(4, 0.1))
        assert np.all(v == 0)
    s.reset_estop()
    v, _ = s.filter(np.zeros(4), np.full(4, 0.1))
    assert np.allclose(v, 0.1)


def test_bad_output_is_zero_with_one_fault_event():
    s = sup()
    events = []
    for bad in ([np.nan, 0, 0, 0], [np.inf, 0, 0, 0], [0, 0, 0], None, "x"):
        v, ev = s.filter(np.zeros(4), bad)
        assert np.all(v == 0) and np.all(np.isfinite(v))
        events.append(ev)
    v, ev = s.filter(np.zeros(4), np.zeros(4), status="qp_failed")
    assert np.all(v == 0)
    assert events[0].kind == "qp_failed" and all(e is None for e in events[1:])
    assert s.qp_failures == 6
    v, ev = s.filter(np.zeros(4), np.full(4, 0.1))
    assert ev.kind == "qp_recovered" and np.allclose(v, 0.1)


def test_velocity_scaling_and_joint_limits():
    s = sup()
    v, _ = s.filter(np.zeros(4), np.array([1.0, 0.5, 0, 0]))
    assert np.allclose(v, [0.5, 0.25, 0, 0])  # direction kept
    v, _ = s.filter(np.array([1.0, -1.0, 0.9999, 0.0]), np.array([0.1, -0.1, 0.4, -0.1]))
    assert v[0] == 0 and v[1] == 0 and v[2] <= (1 - 0.9999) / 0.004 + 1e-12 and v[3] == -0.1
    v, _ = s.filter(np.array([1.0, -1.0, 0, 0]), np.array([-0.1, 0.1, 0, 0]))  # away from limits: allowed
    assert np.allclose(v, [-0.1, 0.1, 0, 0])


def test_deadman():
    s = sup()
    s.teleop(np.array([0.001, 0, 0]), now=10.0)
    assert s.teleop_velocity(10.099)[0] is not None
    v, ev = s.teleop_velocity(10.101)
    assert v is None and ev.kind == "deadman"
    assert s.teleop_velocity(10.2) == (None, None)


class R:
    def __init__(self, visible=True, confidence=0.9):
        self.u, self.v, self.visible, self.confidence = 0.0, 0.0, visible, confidence


def test_measurement_gate_counts():
    s = sup()
    assert s.gate_measurement(None, None, 1.0) is None
    assert s.gate_measurement(R(), 0.5, 1.0) is None  # 0.5 s old > 0.25 s
    assert s.gate_measurement(R(visible=False), 0.95, 1.0) is None
    assert s.gate_measurement(R(confidence=0.1), 0.96, 1.0) is None
    r = R()
    assert s.gate_measurement(r, 0.97, 1.0) is r
    assert s.gate_measurement(r, 0.97, 1.004) is None  # same frame again
    p = s.adaptation_paused
    assert (p["missing"], p["stale"], p["invisible"], p["low_confidence"], p["repeated"]) == (1, 1, 1, 1, 1)
    assert s.adaptation_paused_total == 3


def test_a_zero_teleop_is_a_release_without_a_deadman_warning():
    s = sup()
    s.teleop(np.array([0.001, 0, 0]), now=10.0)
    assert s.teleop_active
    s.teleop(np.zeros(3), now=10.02)  # the console's message when the keys come up
    assert not s.teleop_active
    assert s.teleop_velocity(10.5) == (None, None)  # no deadman event afterwards


def test_measurement_gate_checks_the_pixel_against_the_cameras_own_image():
    """A tracked pixel must lie in the image of the camera the supervisor is given (a rig's intrinsics,
    not the default 1920×1080): u = 1100 px is inside a 2448×2048 image and outside the default one."""
    from controller.kinematics.camera import Intrinsics

    big = Intrinsics(width=2448, height=2048, cx=1224.0, cy=1024.0)
    for K, u, v, ok in ((big, 1100.0, 900.0, True), (None, 1100.0, 0.0, False), (None, 900.0, 500.0, True),
                        (big, 1230.0, 0.0, False), (big, -1224.0, -1024.0, True), (big, np.nan, 0.0, False)):
        s = sup() if K is None else sup(intrinsics=K)
        r = R()
        r.u, r.v = u, v
        assert (s.gate_measurement(r, 0.97, 1.0) is r) == ok, (K, u, v)
        assert s.adaptation_paused["invalid"] == (0 if ok else 1)


def test_the_loop_gates_pixels_with_the_cores_camera():
    """ControlLoop hands the core's intrinsics (the rig's camera in the hardware mode) to its supervisor."""
    from controller.cli.stack import sim_core
    from controller.kinematics.camera import DEFAULT_INTRINSICS, Intrinsics
    from controller.runtime.loop import ControlLoop
    from controller.sim.world import SimDriver, SimWorld

    w = SimWorld(0, "typical")
    core = sim_core(w, "kinematic")
    assert ControlLoop(core, SimDriver(w, 0.004), record=None).supervisor.intrinsics == DEFAULT_INTRINSICS
    core.ctrl.K = Intrinsics(width=2448, height=2048, cx=1224.0, cy=1024.0)  # what the hardware mode sets
    assert ControlLoop(core, SimDriver(w, 0.004), record=None).supervisor.intrinsics.width == 2448
