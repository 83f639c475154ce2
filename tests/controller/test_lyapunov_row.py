"""The Lyapunov row ``x̃ᵀ J_x,â`` (compiled, ``_measurement_kernels.lyapunov_terms``) is the gradient over â of
``V(â) = ½ (βα ‖t̃1‖² + β(1−α) ‖r̃1‖² + (1−β) ‖t̃2‖²)``, by central differences."""

from __future__ import annotations

import numpy as np
import pytest

from controller.control.measurement_model import lyapunov_row
from controller.control.scenario import initial_configuration
from controller.control.task import TaskGains, TaskTarget, rotation_error
from controller.control.trajectory import CIRCLE_CENTER
from controller.kinematics import dq
from controller.kinematics.model import evaluate_model
from controller.kinematics.platform import make_platform, mismatch
from tests.conftest import central_difference


@pytest.mark.parametrize("seed", range(3))
def test_lyapunov_row_is_the_gradient_of_the_weighted_task_error(seed):
    P, g = make_platform(), TaskGains()
    rng = np.random.default_rng(seed)
    a = mismatch(seed, "typical", P)
    q = initial_configuration(P, a, CIRCLE_CENTER) + rng.normal(0, 0.02, 16)
    turn = np.array([1.0, *rng.normal(0, 0.05, 3)])
    r1 = dq.qmul(evaluate_model(P, q, a).pose(0)[:4], turn / np.linalg.norm(turn))
    target = TaskTarget(np.array(CIRCLE_CENTER) + rng.normal(0, 0.01, 3), r1, np.zeros(3),
                        rng.normal(0, 0.1, 3) + [0.0, -0.3, 0.4], np.zeros(3))

    def V(aa):
        m = evaluate_model(P, q, aa)
        t1, t2 = dq.translation(m.pose(0))[1:], dq.translation(m.pose(1))[1:]
        r = rotation_error(m.pose(0)[:4], target.r1)
        return np.array([0.5 * (g.beta * g.alpha * np.sum((t1 - target.t1) ** 2) + g.beta * (1 - g.alpha) * r @ r
                                + (1 - g.beta) * np.sum((t2 - target.t2) ** 2))])

    row = lyapunov_row(evaluate_model(P, q, a, parameters=True), target, g)
    num = central_difference(V, a)[0]
    assert np.abs(row - num).max() < 1e-6 * max(1.0, np.abs(num).max()), np.abs(row - num).max()
