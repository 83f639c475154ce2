"""Property tests of the dual-quaternion algebra (hypothesis), with near-identity samples."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.kinematics import dq

finite = st.floats(-3.0, 3.0, allow_nan=False)
tiny = st.floats(-1e-7, 1e-7, allow_nan=False)


def _pose(v):
    """Unit dual quaternion from 6 numbers via exp of a pure dual quaternion."""
    v = np.asarray(v, dtype=float)
    return dq.exp(np.array([0, *0.5 * v[:3], 0, *0.5 * v[3:]]))


poses = st.one_of(
    st.lists(finite, min_size=6, max_size=6).map(_pose),
    st.lists(tiny, min_size=6, max_size=6).map(_pose),  # near identity
)
quats8 = st.lists(finite, min_size=8, max_size=8).map(np.array)


def same_pose(a, b, tol=1e-9):
    return min(np.abs(a - b).max(), np.abs(a + b).max()) < tol


@settings(max_examples=200, deadline=None)
@given(poses, poses)
def test_unit_closure(x, y):
    assert dq.is_unit(x) and dq.is_unit(y)
    assert dq.is_unit(dq.mul(x, y), tol=1e-9)


@settings(max_examples=200, deadline=None)
@given(quats8, quats8, quats8)
def test_associativity(a, b, c):
    lhs = dq.mul(dq.mul(a, b), c)
    rhs = dq.mul(a, dq.mul(b, c))
    assert np.allclose(lhs, rhs, atol=1e-9 * (1 + np.abs(lhs).max()))


@settings(max_examples=200, deadline=None)
@given(quats8)
def test_inverse(a):
    if np.linalg.norm(a[:4]) < 1e-3:
        return
    assert np.allclose(dq.mul(a, dq.inv(a)), dq.ONE, atol=1e-8)
    assert np.allclose(dq.mul(dq.inv(a), a), dq.ONE, atol=1e-8)


@settings(max_examples=200, deadline=None)
@given(poses)
def test_exp_log_round_trip(x):
    assert same_pose(dq.exp(dq.log(x)), x, tol=1e-9)
    assert np.allclose(dq.mul(x, dq.conj(x)), dq.ONE, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(quats8, quats8)
def test_hamilton_matrices_match_products(a, b):
    assert np.allclose(dq.hamiplus8(a) @ b, dq.mul(a, b), atol=1e-9)
    assert np.allclose(dq.haminus8(b) @ a, dq.mul(a, b), atol=1e-9)
    assert np.allclose(dq.hamiplus4(a[:4]) @ b[:4], dq.qmul(a[:4], b[:4]), atol=1e-9)
    assert np.allclose(dq.haminus4(b[:4]) @ a[:4], dq.qmul(a[:4], b[:4]), atol=1e-9)
    assert np.allclose(dq.C8 @ a, dq.conj(a))
    assert np.allclose(dq.C4 @ a[:4], dq.qconj(a[:4]))


@settings(max_examples=100, deadline=None)
@given(poses, st.lists(finite, min_size=3, max_size=3))
def test_translation_rotation_round_trip(x, t):
    r = dq.rotation(x)
    y = dq.from_rt(r, t)
    assert np.allclose(dq.translation(y)[1:], t, atol=1e-12)
    assert np.allclose(dq.rotation(y), r)
    R = dq.rotation_matrix(r)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    v = np.array([0.3, -0.2, 0.9])
    assert np.allclose(R @ v, dq.qmul(dq.qmul(r, [0, *v]), dq.qconj(r))[1:], atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(poses, st.lists(finite, min_size=3, max_size=3))
def test_adjoint_moves_lines(x, p):
    # Ad(x) of the line through p along l is the line through R p + t along R l
    l = np.array([0.0, 0.6, 0.0, 0.8])
    p4 = np.array([0.0, *p])
    line = np.concatenate([l, dq.cross(p4, l)])
    moved = dq.Ad(x, line)
    R = dq.rotation_matrix(dq.rotation(x))
    l_w = R @ l[1:]
    p_w = R @ np.asarray(p) + dq.translation(x)[1:]
    assert np.allclose(moved[1:4], l_w, atol=1e-9)
    assert np.allclose(moved[5:], np.cross(p_w, l_w), atol=1e-9)


def test_cross_dot_of_pure_quaternions():
    a = np.array([0, 1.0, 2.0, 3.0])
    b = np.array([0, -1.0, 0.5, 2.0])
    assert np.allclose(dq.cross(a, b)[1:], np.cross(a[1:], b[1:]))
    assert np.isclose(dq.dot(a, b)[0], a[1:] @ b[1:])


def test_normalize_and_norm():
    x = _pose([0.1, 0.2, -0.3, 0.4, 0.5, 0.6]) * 3.0
    u = dq.normalize(x)
    assert dq.is_unit(u)
    assert np.allclose(dq.norm(x)[0], 3.0)


def test_bad_shapes_name_the_argument():
    import pytest

    with pytest.raises(ValueError, match="shape"):
        dq.mul(np.zeros(7), np.zeros(8))
    with pytest.raises(ValueError, match="zero primary"):
        dq.inv(np.zeros(8))


@settings(max_examples=200, deadline=None)
@given(poses)
def test_rotation_matrix_round_trip(x):
    r = dq.rotation(x)
    q = dq.from_rotation_matrix(dq.rotation_matrix(r))
    assert min(np.abs(q - r).max(), np.abs(q + r).max()) < 1e-9
