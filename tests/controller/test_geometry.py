"""Distance Jacobians and converters: finite differences and DQ Robotics' own functions."""

import numpy as np
import pytest
from dqrobotics import DQ
from dqrobotics.robot_modeling import DQ_Kinematics
from dqrobotics.utils import DQ_Geometry

from controller.kinematics import dq
from controller.kinematics import geometry as g
from controller.kinematics.platform import make_platform
from tests.conftest import central_difference


def _case(seed):
    rng = np.random.default_rng(seed)
    b = make_platform().r1
    q = rng.uniform(b.q_min, b.q_max)
    return b, q, rng


@pytest.mark.parametrize("seed", range(5))
def test_converters_match_dqrobotics(seed):
    b, q, rng = _case(seed)
    x = b.chain.fkm(q, b.a_nominal)
    J = b.chain.pose_jacobian(q, b.a_nominal)
    X = DQ(x)
    l_c = np.array([0.0, 0.0, 0.0, 1.0])
    assert np.allclose(g.translation_jacobian(J, x), DQ_Kinematics.translation_jacobian(J, X), atol=1e-12)
    assert np.allclose(g.rotation_jacobian(J), DQ_Kinematics.rotation_jacobian(J), atol=1e-12)
    assert np.allclose(g.line_jacobian(J, x, l_c), DQ_Kinematics.line_jacobian(J, X, DQ(l_c)), atol=1e-12)
    assert np.allclose(g.plane_jacobian(J, x, l_c), DQ_Kinematics.plane_jacobian(J, X, DQ(l_c)), atol=1e-12)
    t = dq.translation(x)
    J_t = g.translation_jacobian(J, x)
    p = np.array([0, *rng.uniform(-0.3, 0.3, 3)])
    line = g.plucker_line(rng.normal(size=3), rng.uniform(-0.3, 0.3, 3))
    pi = g.plane(rng.normal(size=3), rng.uniform(-0.3, 0.3, 3))
    cases = [
        (g.point_to_point_distance_jacobian(J_t, t, p), DQ_Kinematics.point_to_point_distance_jacobian(J_t, DQ(t), DQ(p))),
        (g.point_to_line_distance_jacobian(J_t, t, line), DQ_Kinematics.point_to_line_distance_jacobian(J_t, DQ(t), DQ(line))),
        (g.point_to_plane_distance_jacobian(J_t, t, pi), DQ_Kinematics.point_to_plane_distance_jacobian(J_t, DQ(t), DQ(pi))),
    ]
    J_l = g.line_jacobian(J, x, l_c)
    L = dq.Ad(dq.rotation(x).tolist() + [0, 0, 0, 0], l_c.tolist() + [0, 0, 0, 0])
    L = np.concatenate([L[:4], dq.cross(t, L[:4])])
    cases.append((g.line_to_point_distance_jacobian(J_l, L, p), DQ_Kinematics.line_to_point_distance_jacobian(J_l, DQ(L), DQ(p))))
    J_pi = g.plane_jacobian(J, x, l_c)
    cases.append((g.plane_to_point_distance_jacobian(J_pi, p), DQ_Kinematics.plane_to_point_distance_jacobian(J_pi, DQ(p))))
    for ours, ref in cases:
        assert np.allclose(ours, ref, atol=1e-12)
    assert np.isclose(g.point_to_plane_distance(t, pi), DQ_Geometry.point_to_plane_distance(DQ(t), DQ(pi)))
    assert np.isclose(g.point_to_line_squared_distance(t, line), DQ_Geometry.point_to_line_squared_distance(DQ(t), DQ(line)))
    assert np.isclose(g.point_to_point_squared_distance(t, p), DQ_Geometry.point_to_point_squared_distance(DQ(t), DQ(p)))


@pytest.mark.parametrize("seed", range(5))
def test_distance_jacobians_match_finite_differences(seed):
    b, q, rng = _case(seed)
    a = b.a_nominal
    p = rng.uniform(-0.3, 0.3, 3)
    line = g.plucker_line(rng.normal(size=3), rng.uniform(-0.3, 0.3, 3))
    pi = g.plane(rng.normal(size=3), rng.uniform(-0.3, 0.3, 3))
    l_c = np.array([0.0, 0.0, 0.0, 1.0])

    def tip(qq):
        return dq.translation(b.chain.fkm(qq, a))

    def robot_line(qq):
        x = b.chain.fkm(qq, a)
        l = dq.qmul(dq.qmul(x[:4], l_c), dq.qconj(x[:4]))
        return np.concatenate([l, dq.cross(dq.translation(x), l)])

    def robot_plane(qq):
        x = b.chain.fkm(qq, a)
        n = dq.qmul(dq.qmul(x[:4], l_c), dq.qconj(x[:4]))
        return np.concatenate([n, [dq.translation(x) @ n], [0, 0, 0]])

    x = b.chain.fkm(q, a)
    J = b.chain.pose_jacobian(q, a)
    J_t = g.translation_jacobian(J, x)
    t = tip(q)
    checks = [
        (g.point_to_point_distance_jacobian(J_t, t, p), lambda qq: g.point_to_point_squared_distance(tip(qq), p)),
        (g.point_to_line_distance_jacobian(J_t, t, line), lambda qq: g.point_to_line_squared_distance(tip(qq), line)),
        (g.point_to_plane_distance_jacobian(J_t, t, pi), lambda qq: g.point_to_plane_distance(tip(qq), pi)),
        (g.line_to_point_distance_jacobian(g.line_jacobian(J, x, l_c), robot_line(q), p),
         lambda qq: g.line_to_point_squared_distance(p, robot_line(qq))),
        (g.plane_to_point_distance_jacobian(g.plane_jacobian(J, x, l_c), p),
         lambda qq: g.plane_to_point_distance(p, robot_plane(qq))),
        (g.translation_jacobian(J, x), tip),
        (g.line_jacobian(J, x, l_c), robot_line),
        (g.plane_jacobian(J, x, l_c), robot_plane),
    ]
    for ours, f in checks:
        num = central_difference(f, q)
        assert np.abs(ours - num.reshape(ours.shape)).max() < 1e-6


def test_residuals_match_finite_differences():
    rng = np.random.default_rng(3)
    t = np.array([0, *rng.uniform(-0.3, 0.3, 3)])
    p0, v = rng.uniform(-0.3, 0.3, 3), rng.normal(size=3)
    h = 1e-6
    d = lambda s: g.point_to_point_squared_distance(t, p0 + s * v)  # noqa: E731
    assert np.isclose(g.point_to_point_residual(t, [0, *p0], [0, *v]), (d(h) - d(-h)) / (2 * h), atol=1e-6)
    l0, lv = g.plucker_line([0, 0, 1], p0), rng.normal(size=8) * [0, 1, 1, 1, 0, 1, 1, 1]
    d = lambda s: g.point_to_line_squared_distance(t, l0 + s * lv)  # noqa: E731
    assert np.isclose(g.point_to_line_residual(t, l0, lv), (d(h) - d(-h)) / (2 * h), atol=1e-6)
    pi0, piv = g.plane([0, 0, 1], p0), rng.normal(size=8) * [0, 1, 1, 1, 1, 0, 0, 0]
    d = lambda s: g.point_to_plane_distance(t, pi0 + s * piv)  # noqa: E731
    assert np.isclose(g.point_to_plane_residual(t, piv), (d(h) - d(-h)) / (2 * h), atol=1e-6)


def test_primitives_and_errors():
    line = g.plucker_line([0, 0, 2], [1, 0, 0])
    assert np.isclose(g.point_to_line_squared_distance([0, 0, 0, 5], line), 1.0)
    pi = g.plane([0, 0, 1], [0, 0, 0.1])
    assert np.isclose(g.point_to_plane_distance([0, 0, 0.3], pi), 0.2)
    assert np.isclose(g.point_to_plane_distance([0, 0, 0.0], pi), -0.1)
    with pytest.raises(ValueError, match="direction"):
        g.plucker_line([0, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError, match=r"J_t must have shape \(4, k\)"):
        g.point_to_plane_distance_jacobian(np.zeros((3, 2)), [0, 0, 0], pi)
