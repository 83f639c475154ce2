"""Safe start: no motion the controller makes moves the *true* tip faster than the speed cap.

The loop runs in-process with the real core on the simulated platform (typical mismatch), and the
true tip is read from each tick's published state; its speed is measured over 20 ms windows.
"""

import numpy as np
import pytest

from controller.bus.fields import ValidationError
from controller.cli.stack import sim_core
from controller.control.approach import approach_profile, limit_tip_error, plan_approach
from controller.control.trajectory import MAX_TIP_ACCEL, MAX_TIP_SPEED, Workspace, circle, validate_trajectory
from controller.runtime.commands import payload
from controller.runtime.loop import ControlLoop
from controller.runtime.recording import read_run
from controller.sim.world import OracleTrackerSource, SimDriver, SimWorld

WINDOW_TICKS = 5  # 20 ms at 250 Hz


def test_plan_approach_respects_both_caps_and_ends_at_the_goal():
    p0, p1 = np.array([0.01, -0.02, 0.15]), np.array([0.04, 0.0, 0.12])
    traj = plan_approach(p0, p1, MAX_TIP_SPEED, MAX_TIP_ACCEL)
    validate_trajectory(traj)  # the upload checks accept it: speed and acceleration within the caps
    assert np.allclose(traj.position[0], p0) and np.allclose(traj.position[-1], p1, atol=1e-12)
    v = np.linalg.norm(np.diff(traj.position, axis=0), axis=1) / np.diff(traj.t)
    assert v.max() <= 0.75 * MAX_TIP_SPEED * (1 + 1e-9)
    T, peak = approach_profile(np.linalg.norm(p1 - p0), 0.75 * MAX_TIP_SPEED, 0.75 * MAX_TIP_ACCEL)
    assert traj.duration == pytest.approx(T) and peak == pytest.approx(0.75 * MAX_TIP_SPEED)
    short = plan_approach(p0, p0 + [1e-3, 0, 0], MAX_TIP_SPEED, MAX_TIP_ACCEL)  # triangle profile
    assert np.allclose(short.position[-1], p0 + [1e-3, 0, 0])
    assert len(plan_approach(p1, p1, MAX_TIP_SPEED, MAX_TIP_ACCEL)) == 1


def test_limit_tip_error_keeps_the_demand_under_the_cap():
    rng = np.random.default_rng(3)
    for _ in range(200):
        t_hat, t_d, ff = rng.normal(size=3) * 0.05, rng.normal(size=3) * 0.05, rng.normal(size=3) * 0.03
        t1, v, limited = limit_tip_error(t_hat, t_d, ff, 3.0, MAX_TIP_SPEED)
        demand = np.linalg.norm(3.0 * (t1 - t_hat)) + np.linalg.norm(v)
        assert demand <= MAX_TIP_SPEED * (1 + 1e-9)
        e0, e1 = t_d - t_hat, t1 - t_hat
        assert np.dot(e0, e1) >= 0 and np.linalg.norm(np.cross(e0, e1)) <= 1e-12  # same direction
    t1, v, limited = limit_tip_error(np.zeros(3), np.array([1e-3, 0, 0]), np.zeros(3), 3.0, MAX_TIP_SPEED)
    assert not limited and np.allclose(t1, [1e-3, 0, 0])


def test_workspace_clamp_projects_onto_the_cylinder():
    ws = Workspace()
    assert np.allclose(ws.clamp([0.0, 0.0, 0.15]), [0.0, 0.0, 0.15])
    assert np.allclose(ws.clamp([0.16, 0.0, 0.0]), [0.08, 0.0, 0.10])
    ws.check(ws.clamp([0.3, -0.4, 0.5])[None])


@pytest.fixture(scope="module")
def world():
    return SimWorld(0, "typical")


def make_loop(world, tmp_path):
    drv = SimDriver(world, 0.004, realtime=False)
    core = sim_core(world, "kinematic")
    loop = ControlLoop(core, drv, tracker=OracleTrackerSource(drv), rate_hz=250, runs_dir=tmp_path)
    return loop


def cmd(loop, name, **fields):
    r = loop.handle_command(name, payload(name, **fields))
    assert r.accepted, (name, r.reason)
    return r


def run(loop, ticks, tips, **teleop):
    for _ in range(ticks):
        if teleop:
            cmd(loop, "teleop", **teleop)
        s = loop.step()
        tips.append((s.t, np.array(s.tip_position_true)))


def max_window_speed(tips) -> float:
    t = np.array([x[0] for x in tips])
    p = np.array([x[1] for x in tips])
    k = WINDOW_TICKS
    return float(np.max(np.linalg.norm(p[k:] - p[:-k], axis=1) / (t[k:] - t[:-k])))


def test_no_motion_moves_the_true_tip_faster_than_the_cap(world, tmp_path):
    loop = make_loop(world, tmp_path)
    tips: list = []
    run(loop, 25, tips)
    tip0 = tips[-1][1]
    # the first point of this circle lies 3 cm from the tip (the case: 94 mm/s before)
    traj = circle(center=(tip0[0] - 0.04, tip0[1] + 0.03, tip0[2]))
    assert np.linalg.norm(traj.position[0] - tip0) == pytest.approx(0.03, abs=2e-3)
    cmd(loop, "load_trajectory", **{k: v for k, v in traj.to_payload().items() if k not in ("schema", "version")})
    r = cmd(loop, "start")
    assert r.data["approach_m"] == pytest.approx(0.03, abs=2e-3) and 2.0 < r.data["approach_s"] < 3.0
    run(loop, 700, tips)  # the approach (≈ 2.6 s) and the start of the circle
    kinds = [e.kind for e in loop.events]
    assert "approach" in kinds
    assert loop.motion.clock > 0.3, "the trajectory clock runs once the approach is done"
    target = loop.last_state.tip_target
    assert np.linalg.norm(np.array(target) - traj.position_at(loop.motion.clock)) < 1e-3
    checks = {"start 3 cm away": max_window_speed(tips)}

    # resume after teleop: pause, drive 8 mm away, resume → an approach back, not a jump
    tips.clear()
    cmd(loop, "pause")
    run(loop, 200, tips, linear=[0.0, 0.0, 0.01])
    run(loop, 10, tips)
    cmd(loop, "resume")
    run(loop, 500, tips)
    checks["resume after teleop"] = max_window_speed(tips)

    # mode switches and an estimate reset while the trajectory runs
    tips.clear()
    cmd(loop, "mode", mode="adaptive")
    run(loop, 400, tips)
    cmd(loop, "reset_estimate")
    run(loop, 50, tips)
    cmd(loop, "mode", mode="kinematic")
    run(loop, 100, tips)
    checks["mode switches"] = max_window_speed(tips)

    # e-stop, reset, start again from where the tip stopped
    tips.clear()
    cmd(loop, "estop")
    run(loop, 25, tips)
    cmd(loop, "estop_reset")
    run(loop, 25, tips)
    cmd(loop, "start")
    run(loop, 400, tips)
    checks["e-stop reset, start"] = max_window_speed(tips)
    for name, v in checks.items():
        assert v <= MAX_TIP_SPEED, f"{name}: true tip at {1e3 * v:.1f} mm/s > cap {1e3 * MAX_TIP_SPEED} mm/s"
    loop.close()

    # the recorded true tip (one pose every 20 ms) says the same, in every run recorded
    runs = sorted(tmp_path.glob("*.mcap"))
    assert len(runs) == 2  # start → stop (the e-stop), start → close
    for path in runs:
        rows = [(1e-9 * log_time, np.array([m["pose"]["position"][k] for k in "xyz"]))
                for topic, log_time, m in read_run(path, {"/tip/pose_true"}).messages if topic == "/tip/pose_true"]
        p = np.array([r[1] for r in rows])
        t = np.array([r[0] for r in rows])
        assert len(rows) > 50
        assert np.max(np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)) <= MAX_TIP_SPEED


def test_start_refused_while_the_tip_is_outside_the_workspace(world, tmp_path):
    loop = make_loop(world, tmp_path)
    loop.step()
    cmd(loop, "load_trajectory", **{k: v for k, v in circle().to_payload().items() if k not in ("schema", "version")})
    loop.tip_est = np.array([0.0, 0.0, 0.05])  # as if the tip were below the workspace
    r = loop.handle_command("start", payload("start"))
    assert not r.accepted and "tip" in r.reason and "0.1" in r.reason
    with pytest.raises(ValidationError):
        Workspace().check(loop.tip_est[None], "tip")
    loop.close()


def _tilted(r0: np.ndarray, deg: float, axis=(1.0, 0.0, 0.0)) -> np.ndarray:
    """``r0`` turned by ``deg`` about the world ``axis`` (unit quaternions, qw first)."""
    from controller.kinematics import dq

    h = np.deg2rad(deg) / 2
    return dq.qmul(np.concatenate([[np.cos(h)], np.sin(h) * np.asarray(axis)]), r0)


def test_a_ten_degree_drill_tilt_is_tracked_within_one_degree(world, tmp_path):
    """Orientation columns are honoured: the drill turns 10° (ramped at 0.1 rad/s), the tip holds still."""
    from controller.control.approach import rotation_angle
    from controller.kinematics.model import evaluate_model

    loop = make_loop(world, tmp_path)
    tips: list = []
    run(loop, 10, tips)
    core = loop.core
    est = core.last_model
    tip0, r0 = est.translation(0).copy(), est.pose(0)[:4].copy()
    t = np.arange(0.0, 6.0 + 1e-9, 0.02)
    ramp = np.clip(t / 1.75, 0.0, 1.0) * 10.0  # 10° in 1.75 s: 0.1 rad/s, under the 0.2 rad/s cap
    ori = np.array([_tilted(r0, a) for a in ramp])
    cmd(loop, "load_trajectory", t=t.tolist(), position=[tip0.tolist()] * len(t), orientation=ori.tolist())
    cmd(loop, "start")
    rot = []
    for _ in range(int(6.5 * 250)):
        s = loop.step()
        tips.append((s.t, np.array(s.tip_position_true)))
        rot.append((s.t, core.last_model.pose(0)[:4].copy()))
    assert loop.motion.status == "done"
    est_err = np.rad2deg(rotation_angle(core.last_model.pose(0)[:4], ori[-1]))
    true_r = evaluate_model(world.platform, loop.driver.sim.q, world.a_true).pose(0)[:4]
    true_tilt = np.rad2deg(rotation_angle(true_r, r0))
    assert est_err < 1.0, f"estimated drill rotation {est_err:.2f}° from the target"
    assert abs(true_tilt - 10.0) < 1.0, f"the true drill turned {true_tilt:.2f}°"
    w = [rotation_angle(a[1], b[1]) / (b[0] - a[0]) for a, b in zip(rot[:-5:5], rot[5::5], strict=False)]
    assert max(w) <= 0.2 * 1.05, f"drill angular speed {max(w):.3f} rad/s over the cap"
    assert max_window_speed(tips) <= MAX_TIP_SPEED
    loop.close()


def test_orientation_too_fast_is_refused_with_the_cap(world, tmp_path):
    loop = make_loop(world, tmp_path)
    loop.step()
    r0 = loop.core.last_model.pose(0)[:4]
    tip0 = loop.core.last_model.translation(0)
    ori = [r0.tolist(), _tilted(r0, 10.0).tolist()]  # 10° in 0.2 s: 0.87 rad/s
    r = loop.handle_command("load_trajectory", payload("load_trajectory", t=[0.0, 0.2], position=[tip0.tolist()] * 2,
                                                       orientation=ori))
    assert not r.accepted and "orientation[1]" in r.reason and "0.2 rad/s" in r.reason
    loop.close()


def test_a_start_applied_mid_tick_is_published_by_the_tick_that_runs_it(world, tmp_path):
    """``start`` is applied in the command's thread, at once; a tick whose target was read before it
    publishes the status it ran with (not "running" beside an empty target), and the next one runs it."""
    loop = make_loop(world, tmp_path)
    loop.step()
    cmd(loop, "load_trajectory", **{k: v for k, v in circle().to_payload().items() if k not in ("schema", "version")})
    step = loop.core.step

    def racing_step(*a, **k):  # the command thread's start lands while this tick computes
        loop.core.step = step
        cmd(loop, "start")
        return step(*a, **k)

    loop.core.step = racing_step
    s = loop.step()
    assert s.motion == "loaded" and s.tip_target is None
    s = loop.step()
    assert s.motion == "running" and s.tip_target is not None
    loop.close()
