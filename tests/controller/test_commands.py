import numpy as np
import pytest

from controller.bus.fields import ValidationError
from controller.control.trajectory import (
    Trajectory,
    TrajectoryLimits,
    Workspace,
    circle,
    slerp,
    validate_trajectory,
)
from controller.runtime.commands import MAX_TELEOP_SPEED, parse_command, payload


def test_circle_is_valid_and_interpolates():
    tr = validate_trajectory(circle())
    assert tr.duration == pytest.approx(30.0)
    assert np.allclose(tr.position_at(0.0), [0.04, 0, 0.12])
    assert np.allclose(tr.position_at(7.5), [0, 0.04, 0.12], atol=1e-4)
    assert np.allclose(tr.position_at(1e9), tr.position[-1])
    tr2 = Trajectory.from_csv(tr.to_csv())
    assert np.allclose(tr2.position, tr.position, atol=1e-8) and tr2.orientation is None


def test_slerp_and_csv_orientation():
    q0, q1 = np.array([1.0, 0, 0, 0]), np.array([np.cos(0.5), 0, 0, np.sin(0.5)])
    assert np.allclose(slerp(q0, q1, 0.5), [np.cos(0.25), 0, 0, np.sin(0.25)])
    text = f"t,x,y,z,qw,qx,qy,qz\n0,0,0,0.15,1,0,0,0\n10,0.001,0,0.15,{np.cos(0.5):f},0,0,{np.sin(0.5):f}\n"
    tr = validate_trajectory(Trajectory.from_csv(text))  # 1 rad in 10 s: under the 0.2 rad/s cap
    assert np.allclose(tr.orientation_at(5.0), [np.cos(0.25), 0, 0, np.sin(0.25)])
    fast = text.replace("\n10,", "\n1,")
    with pytest.raises(ValidationError, match=r"orientation\[1\].*1.0000 rad/s exceeds 0.2 rad/s"):
        validate_trajectory(Trajectory.from_csv(fast))


def _traj_payload(t, p, **kw):
    return payload("load_trajectory", t=list(t), position=[list(map(float, r)) for r in p], **kw)


def _reject(name, pl, field_prefix, text=None, **kw):
    with pytest.raises(ValidationError) as e:
        parse_command(name, pl, **kw)
    assert e.value.field.startswith(field_prefix), e.value
    if text:
        assert text in e.value.reason, e.value.reason
    return e.value


def test_trajectory_rejections_name_field_and_limit():
    ok_p = [[0, 0, 0.15], [0.001, 0, 0.15], [0.002, 0, 0.15]]
    assert parse_command("load_trajectory", _traj_payload([0, 1, 2], ok_p)).trajectory is not None
    _reject("load_trajectory", _traj_payload([0, 1, 1], ok_p), "t[2]", "strictly increasing")
    _reject("load_trajectory", _traj_payload([0, 1, 2], [[0, 0, 0.15], [0.1, 0, 0.15], [0, 0, 0.15]]),
            "position[1]", "0.08 m")
    _reject("load_trajectory", _traj_payload([0, 1, 2], [[0, 0, 0.15], [0, 0, 0.25], [0, 0, 0.15]]),
            "position[1].z", "[0.1, 0.2]")
    _reject("load_trajectory", _traj_payload([0, 1, 2], [[0, 0, 0.15], [0.03, 0, 0.15], [0.06, 0, 0.15]]),
            "position[1]", "0.02 m/s")
    # speed fine (≤ 0.02 m/s) but the velocity jumps 0 -> 0.019 m/s in 0.2 s: 0.095 m/s² > 0.05
    t = [0, 0.1, 0.2, 0.3]
    p = [[0, 0, 0.15], [0, 0, 0.15], [0.0019, 0, 0.15], [0.0038, 0, 0.15]]
    _reject("load_trajectory", _traj_payload(t, p), "position[", "0.05 m/s²")
    _reject("load_trajectory", '{"schema":"fovcam.cmd.load_trajectory","version":1,"t":[0,NaN],'
                               '"position":[[0,0,0.15],[0,0,0.15]]}', "t[1]", "finite")
    _reject("load_trajectory", _traj_payload([0, 1], ok_p[:2], orientation=[[1, 0, 0, 0], [0.5, 0, 0, 0]]),
            "orientation[1]", "norm")
    _reject("load_trajectory", _traj_payload([0, 1], ok_p), "position")
    big = TrajectoryLimits(max_points=2)
    _reject("load_trajectory", _traj_payload([0, 1, 2], ok_p), "t", "limit of 2", limits=big)
    ws = Workspace(radius_m=0.0005)
    _reject("load_trajectory", _traj_payload([0, 1, 2], ok_p), "position[1]", "0.0005", workspace=ws)


def test_command_envelopes():
    _reject("start", '{"schema":"fovcam.cmd.start","version":7}', "version")
    _reject("start", '{"schema":"fovcam.cmd.stop","version":1}', "schema")
    _reject("start", "{nope", "payload")
    _reject("fly", payload("start"), "command", "unknown")
    _reject("mode", payload("mode", mode="turbo"), "mode", "kinematic")
    _reject("teleop", '{"schema":"fovcam.cmd.teleop","version":1,"linear":[0,NaN,0]}', "linear[1]", "finite")
    c = parse_command("teleop", payload("teleop", linear=[1.0, 0, 0]))
    assert np.linalg.norm(c.linear) == pytest.approx(MAX_TELEOP_SPEED) and "clamped" in c.notes[0]
    assert parse_command("mode", payload("mode", mode="adaptive")).mode == "adaptive"


def test_sample_matches_position_velocity_and_orientation_at():
    t = np.array([0.0, 0.5, 1.5, 3.0])
    p = np.array([[0.0, 0, 0.1], [0.01, 0, 0.1], [0.01, 0.02, 0.11], [0, 0, 0.12]])
    o = np.array([[1.0, 0, 0, 0], [np.cos(0.1), np.sin(0.1), 0, 0], [np.cos(0.2), 0, np.sin(0.2), 0], [1.0, 0, 0, 0]])
    for tr in (Trajectory(t, p), Trajectory(t, p, o), Trajectory(t[:1], p[:1], o[:1])):
        for s in (-1.0, 0.0, 0.25, 0.5, 1.0, 2.9, 3.0, 4.0):
            pos, vel, ori = tr.sample(s)
            assert np.allclose(pos, tr.position_at(s)) and np.allclose(vel, tr.velocity_at(s))
            if tr.orientation is None:
                assert ori is None
            else:
                assert np.allclose(ori, tr.orientation_at(s))


def test_tip_relative_trajectories_move_to_the_tip_and_are_checked_there():
    import numpy as np

    from controller.bus.fields import ValidationError
    from controller.control.trajectory import circle
    from controller.runtime.commands import parse_command, payload

    tip = np.array([0.01, -0.02, 0.15])
    rel = circle(center=(-0.01, 0.0, 0.0), radius=0.01)  # starts at the tip (0, 0, 0)
    body = payload("load_trajectory", t=rel.t.tolist(), position=rel.position.tolist(), frame="tip")
    traj = parse_command("load_trajectory", body, tip=tip).trajectory
    assert np.allclose(traj.position[0], tip) and np.allclose(traj.position - tip, rel.position)
    csv = "# frame: tip\n" + rel.to_csv()
    traj = parse_command("load_trajectory", payload("load_trajectory", csv=csv), tip=tip).trajectory
    assert np.allclose(traj.position[0], tip)
    with pytest.raises(ValidationError, match="frame.*not known"):
        parse_command("load_trajectory", body, tip=None)
    with pytest.raises(ValidationError, match=r"outside workspace \[0.1, 0.2\] m \(tip-relative"):
        parse_command("load_trajectory", body, tip=np.array([0.0, 0.0, 0.199]) + [0, 0, 0.005])
    with pytest.raises(ValidationError, match="frame"):
        parse_command("load_trajectory", {**body, "frame": "camera"}, tip=tip)
    # a world-frame circle at z = 0 is refused with the workspace's z range
    low = circle(center=(0.0, 0.0, 0.0))
    with pytest.raises(ValidationError, match=r"z = 0.0000 m outside workspace \[0.1, 0.2\] m"):
        parse_command("load_trajectory", payload("load_trajectory", t=low.t.tolist(), position=low.position.tolist()))
