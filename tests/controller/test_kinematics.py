"""DH chain kinematics: finite differences, DQ Robotics cross-check, closed forms, input errors."""

import numpy as np
import pytest
from dqrobotics import DQ
from dqrobotics.robot_modeling import DQ_SerialManipulatorDH

from controller.kinematics import dq
from controller.kinematics.chain import DHChain, direction_jacobian, point_jacobian, pose_from_xyz_rpy
from controller.kinematics.platform import make_platform
from tests.conftest import central_difference, random_chain

SEEDS = range(10)


def _setup(seed, types=None):
    rng = np.random.default_rng(seed)
    chain = random_chain(rng, 8, types)
    a = chain.parameters(base=rng.uniform(-0.5, 0.5, 6), effector=rng.uniform(-0.5, 0.5, 6))
    a = a + rng.normal(0, 0.01, a.size)  # a generic point, not the nominal table
    q = rng.uniform(-1.5, 1.5, 8)
    return chain, a, q


def _dqrobotics(chain, a):
    n = chain.n
    dh = a[6 : 6 + 4 * n].reshape(n, 4).T
    robot = DQ_SerialManipulatorDH(np.vstack([dh, chain.joint_types.astype(float)]))
    robot.set_reference_frame(DQ(pose_from_xyz_rpy(a[:6])))
    robot.set_effector(DQ(pose_from_xyz_rpy(a[-6:])))
    return robot


def _sign_aligned(x, ref):
    """Resolve the double cover explicitly: flip x to the sign of ref."""
    return x if np.abs(x - ref).max() <= np.abs(x + ref).max() else -x


@pytest.mark.parametrize("seed", SEEDS)
def test_pose_jacobian_matches_finite_differences(seed):
    chain, a, q = _setup(seed)
    J = chain.pose_jacobian(q, a)
    J_fd = central_difference(lambda qq: chain.fkm(qq, a), q)
    assert J.shape == (8, 8)
    assert np.abs(J - J_fd).max() < 1e-6


@pytest.mark.parametrize("seed", SEEDS)
def test_parameter_jacobian_matches_finite_differences(seed):
    chain, a, q = _setup(seed)
    J_a = chain.parameter_jacobian(q, a)
    J_fd = central_difference(lambda aa: chain.fkm(q, aa), a)
    assert J_a.shape == (8, 44)
    assert np.abs(J_a - J_fd).max() < 1e-6


@pytest.mark.parametrize("to_link", range(8))
def test_intermediate_frame_jacobians_match_finite_differences(to_link):
    chain, a, q = _setup(100 + to_link)
    J = chain.pose_jacobian(q, a, to_link=to_link)
    J_a = chain.parameter_jacobian(q, a, to_link=to_link)
    assert np.abs(J - central_difference(lambda qq: chain.fkm(qq, a, to_link), q)).max() < 1e-6
    assert np.abs(J_a - central_difference(lambda aa: chain.fkm(q, aa, to_link), a)).max() < 1e-6
    assert np.all(J[:, to_link + 1 :] == 0)


@pytest.mark.parametrize("seed", SEEDS)
def test_point_and_direction_jacobians_match_finite_differences(seed):
    chain, a, q = _setup(200 + seed)
    offset = np.array([0.01, -0.02, 0.05])
    axis = np.array([0.0, 0.0, -1.0])

    def point_and_axis(qq, aa):
        x = chain.fkm(qq, aa)
        R = dq.rotation_matrix(x[:4])
        return np.concatenate([dq.translation(x)[1:] + R @ offset, R @ axis])

    k = chain.evaluate(q, a)
    pa = point_and_axis(q, a)
    J_num = central_difference(lambda aa: point_and_axis(q, aa), a)
    J_p = point_jacobian(k.twists, pa[:3])
    J_d = direction_jacobian(k.twists, pa[3:])
    assert np.abs(J_p - J_num[:3]).max() < 1e-6
    assert np.abs(J_d - J_num[3:]).max() < 1e-6
    Jq_num = central_difference(lambda qq: point_and_axis(qq, a), q)
    assert np.abs(point_jacobian(k.twists[:, chain.joint_columns], pa[:3]) - Jq_num[:3]).max() < 1e-6


@pytest.mark.parametrize("seed", SEEDS)
def test_fkm_and_pose_jacobian_match_dqrobotics_mixed_joints(seed):
    chain, a, q = _setup(300 + seed)
    robot = _dqrobotics(chain, a)
    x_ref = robot.fkm(q).vec8()
    x = chain.fkm(q, a)
    J = chain.pose_jacobian(q, a)
    J_ref = robot.pose_jacobian(q)
    sign = 1.0 if np.abs(x - x_ref).max() <= np.abs(x + x_ref).max() else -1.0
    assert np.abs(sign * x - x_ref).max() < 1e-9
    assert np.abs(sign * J - J_ref).max() < 1e-9
    for i in range(7):  # DQ Robotics adds the effector only at the last link
        xi = chain.fkm(q, a, to_link=i)
        Ji = chain.pose_jacobian(q, a, to_link=i)
        xi_ref = robot.fkm(q, i).vec8()
        s = 1.0 if np.abs(xi - xi_ref).max() <= np.abs(xi + xi_ref).max() else -1.0
        assert np.abs(s * xi - xi_ref).max() < 1e-9
        assert np.abs(s * Ji[:, : i + 1] - robot.pose_jacobian(q, i)).max() < 1e-9


@pytest.mark.parametrize("branch", ["r1", "r2"])
def test_platform_branches_match_dqrobotics(branch):
    b = getattr(make_platform(), branch)
    rng = np.random.default_rng(7)
    robot = _dqrobotics(b.chain, b.a_nominal)
    for _ in range(10):
        q = rng.uniform(b.q_min, b.q_max)
        x = chain_x = b.chain.fkm(q, b.a_nominal)
        x_ref = robot.fkm(q).vec8()
        x = _sign_aligned(chain_x, x_ref)
        s = 1.0 if x is chain_x else -1.0
        assert np.abs(x - x_ref).max() < 1e-9
        assert np.abs(s * b.chain.pose_jacobian(q, b.a_nominal) - robot.pose_jacobian(q)).max() < 1e-9


def test_planar_two_link_closed_form():
    l1, l2 = 0.3, 0.2
    chain = DHChain([0, 0], [0, 0], [l1, l2], [0, 0], [0, 0])
    a = chain.parameters()
    for q in ([0.3, -0.7], [1.2, 0.4], [-2.0, 2.5]):
        t = dq.translation(chain.fkm(q, a))[1:]
        expected = [l1 * np.cos(q[0]) + l2 * np.cos(q[0] + q[1]), l1 * np.sin(q[0]) + l2 * np.sin(q[0] + q[1]), 0]
        assert np.allclose(t, expected, atol=1e-12)


def test_prismatic_joint_translates_along_z():
    chain = DHChain([0], [0.1], [0], [0], [1])
    a = chain.parameters()
    assert np.allclose(dq.translation(chain.fkm([0.25], a))[1:], [0, 0, 0.35])


def test_array_likes_and_shape_errors():
    chain = DHChain([0, 0], [0, 0], [0.3, 0.2], [0, 0], [0, 1])
    a = list(chain.parameters())
    assert chain.fkm([0.1, 0.2], a).shape == (8,)
    with pytest.raises(ValueError, match=r"q must have shape \(2,\)"):
        chain.fkm([0.1, 0.2, 0.3], a)
    with pytest.raises(ValueError, match=r"a must have shape \(20,\)"):
        chain.fkm([0.1, 0.2], a[:-1])
    with pytest.raises(ValueError, match="joint_types"):
        DHChain([0], [0], [0], [0], [2])
    with pytest.raises(ValueError, match="alpha must have 2"):
        DHChain([0, 0], [0, 0], [0, 0], [0], [0, 0])
    with pytest.raises(ValueError, match="to_link"):
        chain.fkm([0.1, 0.2], a, to_link=5)
    with pytest.raises(ValueError, match=r"base must have shape \(6,\)"):
        chain.parameters(base=(0, 0, 0))


def test_parameter_layout():
    chain = DHChain([0.1, 0.2], [0.3, 0.4], [0.5, 0.6], [0.7, 0.8], [0, 1])
    a = chain.parameters(base=(1, 2, 3, 4, 5, 6), effector=(7, 8, 9, 10, 11, 12))
    assert a.shape == (6 + 8 + 6,)
    assert np.allclose(a[6:14], [0.1, 0.3, 0.5, 0.7, 0.2, 0.4, 0.6, 0.8])
    assert chain.joint_columns.tolist() == [6, 11]
