"""Rotation teleop: the drill rates' geometry, their integration, the tilt limit, and the live loop.

Sign convention under test (controller.control.drill_teleop): "tilt right" in camera axes leans the
drill's shank toward image +u about the tip: the image of the shank point ``tip − L a`` (``a`` the
true drill axis, L = 10 mm) moves toward +u relative to the image of the tip, in the true camera.
The loop runs in-process with the real core on the simulated platform (typical mismatch); the true
drill rotation is the true model's at each tick's joint positions, its rate measured over 20 ms
windows of controller time.
"""

import math

import numpy as np
import pytest

from controller.control.approach import rotation_angle
from controller.control.drill_teleop import (
    MAX_DRILL_TILT_DEG,
    clamp_tilt,
    drill_angular_velocity,
    drill_axis,
    integrate_rotation,
    tilt_deg,
)
from controller.control.trajectory import MAX_TIP_ANGULAR_SPEED
from controller.kinematics import camera, dq
from controller.kinematics.model import evaluate_model
from controller.runtime.commands import MAX_TELEOP_ANGULAR, parse_command, payload
from tests.controller.test_safe_start import WINDOW_TICKS, cmd, make_loop

RNG = np.random.default_rng(7)


def random_rotation() -> np.ndarray:
    q = RNG.normal(size=4)
    return q / np.linalg.norm(q)


def test_a_tilt_turns_the_shank_toward_its_direction_and_a_spin_turns_about_the_drill():
    for _ in range(50):
        r, frame_R = random_rotation(), dq.rotation_matrix(random_rotation())
        a = drill_axis(r)
        for k, rate in ((0, 0.1), (1, -0.05)):
            rates = [0.0, 0.0, 0.0]
            rates[k] = rate
            w = drill_angular_velocity(rates, frame_R, a)
            s_dot = np.cross(w, -a)  # the shank direction s = −a turns at ω × s
            assert np.dot(w, a) == pytest.approx(0.0, abs=1e-12)  # a tilt never spins the drill
            assert np.linalg.norm(s_dot) == pytest.approx(abs(rate))
            assert np.sign(np.dot(s_dot, frame_R[:, k])) == np.sign(rate)  # toward ±e_k as the rate says
            assert np.dot(s_dot, frame_R[:, 1 - k]) == pytest.approx(0.0, abs=1e-12)  # not along the other axis
        assert np.allclose(drill_angular_velocity([0, 0, 0.15], frame_R, a), 0.15 * a)
    a = np.array([0.0, 1.0, 0.0])  # a tilt toward the drill's own axis has no direction: nothing
    assert np.allclose(drill_angular_velocity([0, 0.1, 0], np.eye(3), a), 0)


def test_integration_turns_by_omega_dt_about_omega_in_the_world():
    r = random_rotation()
    w = np.array([0.03, -0.12, 0.05])
    r1 = integrate_rotation(r, w, 0.004)
    assert rotation_angle(r, r1) == pytest.approx(np.linalg.norm(w) * 0.004, rel=1e-5)  # (acos near 1)
    R, R1 = dq.rotation_matrix(r), dq.rotation_matrix(r1)
    axis = w / np.linalg.norm(w)
    assert np.allclose(R1 @ R.T @ axis, axis)  # a world-frame rotation about ω
    rn = r
    for _ in range(250):  # 1 s in 250 Hz ticks = one turn by |ω| · 1 s
        rn = integrate_rotation(rn, w, 0.004)
    assert np.allclose(np.abs(np.dot(rn, integrate_rotation(r, w, 1.0))), 1.0)


def test_clamp_tilt_stops_at_the_limit_and_keeps_the_spin():
    a0 = np.array([0.0, -0.5, -math.sqrt(3) / 2])
    r0 = dq.from_rotation_matrix(np.column_stack(_frame_with_z(a0)))
    assert tilt_deg(drill_axis(r0), a0) == pytest.approx(0.0, abs=1e-6)
    tilt_axis = np.cross(a0, [1.0, 0, 0])
    tilt_axis /= np.linalg.norm(tilt_axis)
    r29 = integrate_rotation(r0, tilt_axis, math.radians(29.0))
    r32 = integrate_rotation(r29, tilt_axis, math.radians(3.0))
    assert clamp_tilt(r29, r0, a0) == (pytest.approx(r29), False)
    r, clamped = clamp_tilt(r32, r29, a0)
    assert clamped and tilt_deg(drill_axis(r), a0) == pytest.approx(MAX_DRILL_TILT_DEG, abs=1e-9)
    spun = integrate_rotation(r32, drill_axis(r32), 0.4)  # the same tilt, turned 0.4 rad about the drill
    rs, _ = clamp_tilt(spun, r29, a0)
    assert rotation_angle(r, rs) == pytest.approx(0.4, abs=1e-9)  # the clamp took the tilt back, not the spin
    # a rotation already past the limit (a trajectory's) may come back but not go further
    r35 = integrate_rotation(r0, tilt_axis, math.radians(35.0))
    assert not clamp_tilt(integrate_rotation(r35, tilt_axis, -0.01), r35, a0)[1]
    r, clamped = clamp_tilt(integrate_rotation(r35, tilt_axis, 0.01), r35, a0)
    assert clamped and tilt_deg(drill_axis(r), a0) == pytest.approx(35.0, abs=1e-9)


def _frame_with_z(z):
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    return x, np.cross(z, x), z


def test_angular_fields_are_validated_and_capped():
    c = parse_command("teleop", payload("teleop", linear=[0, 0, 0], angular=[0.0, 0.5, 0.0], axes="camera"))
    assert np.linalg.norm(c.angular) == pytest.approx(MAX_TELEOP_ANGULAR)
    assert c.notes == [f"angular clamped to {MAX_TELEOP_ANGULAR} rad/s"]
    for bad, reason in (([0.1, 0.0], "angular: must have 3 elements, got 2"),
                        ([0.1, "x", 0], "angular[1]: must be a finite number, got 'x'")):
        with pytest.raises(Exception) as e:
            parse_command("teleop", payload("teleop", linear=[0, 0, 0], angular=bad))
        assert str(e.value) == reason


# ------------------------------------------------------------------ the live loop, in-process
@pytest.fixture(scope="module")
def world():
    from controller.sim.world import SimWorld

    return SimWorld(0, "typical")


def true_state(loop, world, s):
    """(t [s], true drill rotation, true tip [m], true camera pose, estimated drill rotation) of state ``s``."""
    m = evaluate_model(loop.core.platform, np.array(s.q), world.a_true)
    est = evaluate_model(loop.core.platform, np.array(s.q), loop.core.ctrl.a_hat)
    return s.t, m.pose(0)[:4].copy(), np.array(s.tip_position_true), np.array(s.camera_pose_true), est.pose(0)[:4]


def hold(loop, world, ticks, angular, axes="camera"):
    out = []
    for _ in range(ticks):
        if angular is not None:
            cmd(loop, "teleop", linear=[0, 0, 0], angular=angular, axes=axes)
        out.append(true_state(loop, world, loop.step()))
    return out


def window_rates(samples):
    """The true drill's angular speed [rad/s] over consecutive 20 ms windows of controller time."""
    return np.array([rotation_angle(samples[i][1], samples[i + WINDOW_TICKS][1])
                     / (samples[i + WINDOW_TICKS][0] - samples[i][0])
                     for i in range(0, len(samples) - WINDOW_TICKS, WINDOW_TICKS)])


def shank_in_image(sample, cam, length=0.01):
    """Image (u, v) [px] of the shank point ``tip − length · a`` minus that of the tip, in camera ``cam``."""
    _, r, tip, _, _ = sample
    R, t = dq.rotation_matrix(dq.rotation(cam)), dq.translation(cam)[1:]
    uv = [camera.project_camera(camera.camera_point(R, t, p)) for p in (tip, tip - length * drill_axis(r))]
    return np.array(uv[1]) - np.array(uv[0])


def test_rotation_teleop_tilts_as_the_image_says_at_the_cap_and_holds_on_release(world, tmp_path):
    loop = make_loop(world, tmp_path)
    loop.record = None
    r = loop.handle_command("teleop", payload("teleop", linear=[0, 0, 0], angular=[0.1, 0, 0]))
    assert not r.accepted and r.reason.startswith("angular: rotation teleop refused")  # no drill pose yet
    rest = hold(loop, world, 20, None)
    cam = rest[-1][3]
    right = hold(loop, world, 250, [0.1, 0, 0])  # 1 s of "tilt right" at 0.1 rad/s
    cmd(loop, "teleop", linear=[0, 0, 0], angular=[0, 0, 0])  # the console's release: a zero velocity
    still = hold(loop, world, 125, None)
    up = hold(loop, world, 250, [0, -0.1, 0])  # camera axes: image up is −y
    cmd(loop, "teleop", linear=[0, 0, 0], angular=[0, 0, 0])
    hold(loop, world, 125, None)
    fast = hold(loop, world, 250, [0, 0, 1.0])  # a spin asked 5× over the cap
    d_right = shank_in_image(right[-1], cam) - shank_in_image(rest[-1], cam)
    d_up = shank_in_image(up[-1], cam) - shank_in_image(up[0], cam)
    turned = rotation_angle(rest[-1][1], right[-1][1])
    after = rotation_angle(still[0][1], still[-1][1])  # in the 0.5 s after release
    tips = np.array([s[2] for s in rest + right + still + up + fast])
    rates = window_rates(right + still + up + fast)
    a0 = drill_axis(rest[-1][1])
    spin_tilt = [tilt_deg(drill_axis(fast[-1][i]), drill_axis(fast[0][i])) for i in (1, 4)]  # true, estimated
    print(f"tilt right: shank moved {d_right.round(1)} px, turned {math.degrees(turned):.2f}° in 1 s; "
          f"tilt up {d_up.round(1)} px; after release {math.degrees(after):.3f}°; max rate over 20 ms "
          f"{rates.max():.4f} rad/s; spin moved the axis {spin_tilt[0]:.2f}° (true), {spin_tilt[1]:.3f}° (estimated); "
          f"tip wandered {1e3 * np.linalg.norm(tips - tips[0], axis=1).max():.2f} mm")
    assert d_right[0] > 10 and abs(d_right[1]) < 0.5 * d_right[0], d_right  # image right: +u
    assert d_up[1] < -10 and abs(d_up[0]) < 0.5 * abs(d_up[1]), d_up  # image up: −v
    assert 0.5 * 0.1 < turned <= 0.1 * 1.05  # about the commanded 0.1 rad/s, never more
    assert rates.max() <= MAX_TIP_ANGULAR_SPEED * 1.05, rates.max()  # the cap, the spin asked 1 rad/s
    assert rotation_angle(fast[0][1], fast[-1][1]) > 0.5 * MAX_TIP_ANGULAR_SPEED  # it did spin, at about the cap
    # about the drill's own axis, as the controller's model has it; the true axis moves by the model's error
    assert spin_tilt[1] < 0.2 and spin_tilt[0] < 3.0, spin_tilt
    assert math.degrees(after) < 0.1  # released: the drill holds
    assert np.linalg.norm(tips - tips[0], axis=1).max() < 1e-3  # the tip stays where it was (< 1 mm)
    assert tilt_deg(drill_axis(still[-1][1]), a0) < MAX_DRILL_TILT_DEG
    loop.close()


def test_the_tilt_limit_holds_with_one_event(world, tmp_path):
    loop = make_loop(world, tmp_path)
    loop.record = None
    rest = hold(loop, world, 20, None)
    a0 = drill_axis(loop.core.scenario.r1_hold)  # the start axis (estimated model)
    a0_true = drill_axis(rest[-1][1])
    pushed = hold(loop, world, 1500, [MAX_TELEOP_ANGULAR, 0, 0], axes="world")  # 6 s at the cap: 69° asked
    est_tilts = [tilt_deg(drill_axis(s[4]), a0) for s in pushed]
    hold_tilt = tilt_deg(drill_axis(loop.core._hold_r), a0)
    true_tilt = max(tilt_deg(drill_axis(s[1]), a0_true) for s in pushed)
    events = [e for e in loop.events if e.kind == "tilt_limit"]
    print(f"tilt after 6 s pushing: {est_tilts[-1]:.3f}° estimated (max {max(est_tilts):.3f}°), held "
          f"{hold_tilt:.4f}°, {true_tilt:.3f}° true (max); state {loop.last_state.drill_tilt_deg:.3f}°; "
          f"events {[e.message for e in events]}")
    assert hold_tilt == pytest.approx(MAX_DRILL_TILT_DEG, abs=1e-6)  # the held rotation stops at the limit
    # the drill follows the held rotation up to the limit (a lag of a few degrees: the task QP weighs the
    # rotation against the other rows) and never past it
    assert MAX_DRILL_TILT_DEG - 3.0 < est_tilts[-1] and max(est_tilts) < MAX_DRILL_TILT_DEG + 0.05
    assert loop.last_state.drill_tilt_deg == pytest.approx(est_tilts[-1], abs=0.05)
    assert true_tilt < MAX_DRILL_TILT_DEG + 1.0
    assert len(events) == 1 and "30°" in events[0].message and events[0].level == "warning"
    back = hold(loop, world, 250, [-MAX_TELEOP_ANGULAR, 0, 0], axes="world")  # tilting back is allowed at once
    assert tilt_deg(drill_axis(back[-1][1]), a0_true) < true_tilt - 5.0
    loop.close()
