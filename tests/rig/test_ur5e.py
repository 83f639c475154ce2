"""rigs/robots/ur5e.json against UR's standard DH by hand and dqrobotics; rigs/ur5e_pair.toml's start pose."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from dqrobotics import DQ
from dqrobotics.robot_modeling import DQ_SerialManipulatorDH

from controller.control.constraints import RobotCollision, StageCollision, merge_collision_specs
from controller.control.scenario import initial_configuration
from controller.experiment.run import ExperimentConfig, run_experiment
from controller.kinematics import dq
from controller.kinematics.camera import FOCUS_DISTANCE_M
from controller.kinematics.model import evaluate_model
from controller.rig import load_robot
from controller.sim.setup import check_rig, sim_setup

ROOT = Path(__file__).resolve().parents[2]
UR5E = ROOT / "rigs" / "robots" / "ur5e.json"
PAIR = ROOT / "rigs" / "ur5e_pair.toml"
# UR's published standard DH of the UR5e (θ offsets 0) [m, rad]
D = [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]
A = [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]
ALPHA = [math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0]


def _dh_product(q) -> np.ndarray:
    """4×4 flange pose: Π Rz(q_i) Tz(d_i) Tx(a_i) Rx(α_i), written out."""
    T = np.eye(4)
    for qi, d, a, al in zip(q, D, A, ALPHA, strict=True):
        c, s, ca, sa = math.cos(qi), math.sin(qi), math.cos(al), math.sin(al)
        T = T @ np.array([[c, -s * ca, s * sa, a * c], [s, c * ca, -c * sa, a * s], [0, sa, ca, d], [0, 0, 0, 1]])
    return T


def test_ur5e_file_is_urs_table_and_limits():
    r = load_robot(UR5E)
    assert np.array_equal(r.chain.d, D) and np.array_equal(r.chain.a, A)
    assert np.array_equal(r.chain.alpha, np.deg2rad([90, 0, 0, 90, -90, 0])) and not r.chain.theta.any()
    assert np.array_equal(r.q_max, np.full(6, 2 * np.pi)) and np.array_equal(r.q_min, np.full(6, -2 * np.pi))
    assert np.array_equal(r.qd_max, np.full(6, np.pi)) and np.array_equal(r.qd_min, np.full(6, -np.pi))


@pytest.mark.parametrize("seed", range(5))
def test_ur5e_fkm_matches_the_hand_dh_product_and_dqrobotics(seed):
    r = load_robot(UR5E)
    doc = json.loads(UR5E.read_text())
    ref = DQ_SerialManipulatorDH(np.vstack([np.deg2rad(doc["theta"]), doc["d"], doc["a"],
                                            np.deg2rad(doc["alpha"]), doc["types"]]))
    q = np.random.default_rng(seed).uniform(-np.pi, np.pi, 6)
    x = r.chain.fkm(q, r.parameters)
    T = _dh_product(q)
    assert np.abs(dq.rotation_matrix(x[:4]) - T[:3, :3]).max() < 1e-14
    assert np.abs(dq.translation(x)[1:] - T[:3, 3]).max() < 1e-14
    theirs = ref.fkm(q).vec8()
    sign = 1.0 if np.abs(x - theirs).max() <= np.abs(x + theirs).max() else -1.0
    assert np.abs(x - sign * theirs).max() < 1e-14
    assert isinstance(ref.fkm(q), DQ)


def test_ur5e_zero_pose_is_urs():
    """At q = 0 the UR5e lies stretched along its base −x: flange at (−(a2 + a3)… ) = (−0.8172, −0.2329, 0.0628)."""
    r = load_robot(UR5E)
    t = dq.translation(r.chain.fkm(np.zeros(6), r.parameters))[1:]
    assert np.allclose(t, [-0.8172, -0.1333 - 0.0996, 0.1625 - 0.0997], atol=1e-15)


@pytest.mark.parametrize("seed", range(4))
def test_ur5e_pair_start_pose_is_in_view_clear_and_far_from_singularities(seed):
    s = sim_setup(seed, "typical", PAIR)
    tip = np.array([s.circle_center[0] + s.circle_radius, s.circle_center[1], s.circle_center[2]])
    q0 = initial_configuration(s.platform, s.a_true, tip, s.q_guess)
    m = evaluate_model(s.platform, q0, s.a_true)
    t1, t2 = m.translation(0), m.translation(1)
    assert np.abs(t1 - [0.04, 0.0, 0.12]).max() < 1e-6  # the circle start, centre + (r, 0, 0)
    assert abs(np.linalg.norm(t1 - t2) - FOCUS_DISTANCE_M) < 1e-6
    axis_angle = math.acos(min(1.0, float(m.optical_axis() @ (t1 - t2)) / np.linalg.norm(t1 - t2)))
    assert axis_angle < 1e-5  # the optical axis goes through the tip (rad)
    h = m.collision_rows(merge_collision_specs([StageCollision(s.platform), RobotCollision()]))[0]
    assert h.min() > 0.03  # every stage and robot-robot constraint clear by > 0.03 (m or m²)
    for i, b in enumerate(s.platform.branches):
        qi = q0[8 * i: 8 * i + 8]
        assert abs(qi[0]) < np.deg2rad(2) and abs(qi[1]) < 0.01  # stage and rail near their middle
        sv = np.linalg.svd(b.chain.pose_jacobian(qi, s.a_true[44 * i: 44 * i + 44])[:, 2:], compute_uv=False)
        assert sv.min() > 0.09  # the UR5e's own 6 joints, far from a singular pose
        elbow, wrist2 = abs(qi[4]), abs(qi[6])  # UR J3 (elbow), J5 (wrist 2: singular at 0, π)
        assert np.deg2rad(100) < elbow < np.deg2rad(140) and np.deg2rad(60) < wrist2 < np.deg2rad(120)


def test_ur5e_pair_rig_checks_and_a_short_adaptive_run_keeps_the_tip():
    rig = check_rig(PAIR)
    assert rig.r1.home is not None and rig.workspace.circle_z_m == 0.12
    r = run_experiment(ExperimentConfig(controller="adaptive", duration=10.0, seed=0, keep_series=False, rig=str(PAIR)))
    assert r["rig"] == "ur5e_pair" and r["duration_ratio"] >= 0.99
    assert r["collisions"] == 0 and r["qp_failures"] == 0 and r["a_hat_within_bounds"]
