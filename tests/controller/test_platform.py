"""The platform: nominal geometry reaches the experiment, mismatch profiles are reproducible and sized."""

import numpy as np
import pytest

from controller.kinematics import dq
from controller.kinematics.platform import (
    MISMATCH_PROFILES,
    make_platform,
    mismatch,
    parameter_bounds,
    parameter_kinds,
)


def test_parameter_vector_sizes():
    P = make_platform()
    assert P.r1.a_nominal.shape == (44,) and P.r2.a_nominal.shape == (44,)
    assert P.a_nominal.shape == (88,)
    assert P.q_min.shape == P.q_max.shape == P.q_dot_max.shape == (16,)
    assert np.all(P.q_min < P.q_max) and np.all(P.q_dot_max > 0)


def test_mismatch_is_reproducible_and_within_profile():
    P = make_platform()
    a1 = mismatch(3, "typical", P)
    assert np.array_equal(a1, mismatch(3, "typical", P))
    assert not np.array_equal(a1, mismatch(4, "typical", P))
    assert np.array_equal(mismatch(0, "none", P), P.a_nominal)
    kinds = parameter_kinds()
    for b, err in ((P.r1, a1[:44] - P.r1.a_nominal), (P.r2, a1[44:] - P.r2.a_nominal)):
        half = np.asarray(MISMATCH_PROFILES["typical"][b.name])[kinds]
        assert np.all(np.abs(err) <= half + 1e-15)
    # camera extrinsics of R2 are the largest angular errors: up to 1°
    assert np.rad2deg(np.abs(a1[44 + 41 : 44 + 44] - P.r2.a_nominal[41:])).max() <= 1.0
    with pytest.raises(ValueError, match="profile"):
        mismatch(0, "huge")


def test_bounds_contain_every_typical_mismatch():
    P = make_platform()
    lo, hi = parameter_bounds(P)
    for seed in range(20):
        a = mismatch(seed, "typical", P)
        assert np.all(a >= lo) and np.all(a <= hi)


def test_typical_mismatch_moves_tip_by_millimetres():
    """A realistic profile: the drill tip moves by a few mm, the camera view by about a degree."""
    P = make_platform()
    rng = np.random.default_rng(0)
    b = P.r1
    errs = []
    for seed in range(10):
        a_true = mismatch(seed, "typical", P)[:44]
        q = rng.uniform(b.q_min, b.q_max) * 0.3
        t_nom = dq.translation(b.chain.fkm(q, b.a_nominal))[1:]
        t_true = dq.translation(b.chain.fkm(q, a_true))[1:]
        errs.append(np.linalg.norm(t_true - t_nom))
    assert 0.5e-3 < np.median(errs) < 10e-3


def test_the_commanded_circle_is_the_platforms_experiment_circle():
    from controller.control.trajectory import CIRCLE_CENTER, circle
    from controller.kinematics.platform import TIP_CIRCLE_PERIOD, TIP_CIRCLE_RADIUS, TIP_CIRCLE_Z

    assert CIRCLE_CENTER[2] == TIP_CIRCLE_Z
    tr = circle()
    assert np.allclose(np.linalg.norm(tr.position[:, :2], axis=1), TIP_CIRCLE_RADIUS)
    assert tr.duration == TIP_CIRCLE_PERIOD
    p, v, r = tr.sample(1.0)
    assert np.isclose(np.linalg.norm(v), 2 * np.pi * TIP_CIRCLE_RADIUS / TIP_CIRCLE_PERIOD, rtol=1e-3) and r is None
