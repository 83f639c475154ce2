"""Constraint rows: values and Jacobians (joint and parameter space) against finite differences."""

import numpy as np
import pytest

from controller.control.constraints import (
    FieldOfViewCone,
    FocusBand,
    JointPositionLimits,
    RobotCollision,
    StageCollision,
    default_constraints,
    stack_rows,
)
from controller.control.scenario import initial_configuration
from controller.kinematics.model import evaluate_model
from controller.kinematics.platform import make_platform, mismatch
from tests.conftest import central_difference

P = make_platform()


def _state(seed):
    a = mismatch(seed, "typical", P)
    q = initial_configuration(P, a, [0.04, 0.0, 0.12])
    rng = np.random.default_rng(seed)
    return q + rng.normal(0, 0.02, 16), P.a_nominal + (a - P.a_nominal) * 0.5


FAMILIES = [
    lambda: JointPositionLimits(P),
    lambda: StageCollision(P),
    lambda: RobotCollision(),
    lambda: FieldOfViewCone(),
    lambda: FocusBand(),
]


@pytest.mark.parametrize("make", FAMILIES)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_row_jacobians_match_finite_differences(make, seed):
    c = make()
    q, a = _state(seed)
    rows = c.rows(evaluate_model(P, q, a, parameters=True), parameters=True)
    assert rows.h.shape == (c.n_rows,) and rows.J_q.shape == (c.n_rows, 16) and rows.J_a.shape == (c.n_rows, 88)
    Jq_num = central_difference(lambda qq: c.rows(evaluate_model(P, qq, a)).h, q)
    Ja_num = central_difference(lambda aa: c.rows(evaluate_model(P, q, aa)).h, a)
    assert np.abs(rows.J_q - Jq_num).max() < 1e-6
    assert np.abs(rows.J_a - Ja_num).max() < 1e-6


def test_fixed_row_count_and_stacking():
    cons = default_constraints(P)
    q, a = _state(0)
    m = evaluate_model(P, q, a, parameters=True)
    rows = [c.rows(m, parameters=True) for c in cons]
    A_q, b_q, A_a, h, eta = stack_rows(rows, parameters=True)
    n = sum(c.n_rows for c in cons)
    assert A_q.shape == (n, 16) and A_a.shape == (n, 88) and b_q.shape == h.shape == (n,)
    assert np.allclose(b_q, eta * h)


def test_fov_row_is_the_cone_angle():
    q, a = _state(1)
    m = evaluate_model(P, q, a)
    c = FieldOfViewCone(margin=0.0)
    v = m.translation(0) - m.translation(1)
    angle = np.arccos(v @ m.optical_axis() / np.linalg.norm(v))
    assert np.isclose(c.rows(m).h[0], np.cos(angle) - np.cos(c.theta_safe))


def test_focus_rows_are_the_squared_band():
    q, a = _state(2)
    m = evaluate_model(P, q, a)
    d2 = np.sum((m.translation(0) - m.translation(1)) ** 2)
    f = FocusBand(margin=0.0)
    assert np.allclose(f.rows(m).h, [d2 - 0.400**2, 0.410**2 - d2])


def test_bad_gains_and_margins_are_rejected():
    with pytest.raises(ValueError, match="eta"):
        FieldOfViewCone(eta=0)
    with pytest.raises(ValueError, match="margin"):
        FieldOfViewCone(margin=1.0)
    with pytest.raises(ValueError, match="band"):
        FocusBand(band=-1)
