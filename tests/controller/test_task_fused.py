"""The task QP's compiled tick (``_tick_kernels.task_tick``, the default families in one call) against the
family-by-family path it replaces: the same numbers to the bit, the same rows, margins and counters."""

import numpy as np

from controller.control.constraints import StageCollision, default_constraints
from controller.control.scenario import initial_configuration
from controller.control.task import TaskController, TaskTarget
from controller.kinematics.camera import ViewLimits
from controller.kinematics.model import evaluate_model
from controller.kinematics.platform import make_platform, mismatch

P = make_platform()
Q0 = initial_configuration(P, P.a_nominal, [0.04, 0.0, 0.12])


class _Stage(StageCollision):
    """The same stage rows through a type the fused tick does not take: the family-by-family path."""


def _pair(view=None):
    fused = TaskController(P, default_constraints(P, view))
    cons = default_constraints(P, view)
    cons[1] = _Stage(P)
    plain = TaskController(P, cons)
    assert fused._fused is not None and plain._fused is None
    return fused, plain


def _targets(rng, m, axis: bool):
    t1 = m.translation(0) + rng.normal(0, 3e-3, 3)
    r1 = m.pose(0)[:4] + rng.normal(0, 0.02, 4)
    kw = {}
    if axis:  # R2's neutral axis (--neutral auto)
        l2 = -m.rotation_matrix(1)[:, 2] + rng.normal(0, 0.05, 3)
        kw = {"l2": l2 / np.linalg.norm(l2), "l2_dot": rng.normal(0, 0.01, 3), "l2_lever": 0.4}
    return TaskTarget(t1, r1 / np.linalg.norm(r1), rng.normal(0, 2e-3, 3), m.translation(1) + rng.normal(0, 2e-3, 3),
                      rng.normal(0, 1e-3, 3), **kw)


def _same_step(fused, plain, m, target):
    a, b = fused.step(m, target), plain.step(m, target)
    assert np.array_equal(a.q_dot, b.q_dot) and a.status == b.status and a.iterations == b.iterations
    assert a.relaxed == b.relaxed
    for ra, rb in zip(fused.last_rows, plain.last_rows, strict=True):
        assert ra.family == rb.family
        assert np.array_equal(ra.h, rb.h) and np.array_equal(ra.J_q, rb.J_q) and np.array_equal(ra.eta, rb.eta)
    assert fused.last_minima() == plain.last_minima()
    assert [(k, getattr(fused.qp, k)) for k in ("solves", "fast", "constrained")] == \
        [(k, getattr(plain.qp, k)) for k in ("solves", "fast", "constrained")]
    return a


def test_the_fused_tick_gives_the_family_path_numbers_to_the_bit():
    rng = np.random.default_rng(3)
    fused, plain = _pair()
    a_true = mismatch(4, "typical", P)
    active = 0
    for k in range(60):
        q = Q0 + rng.normal(0, 0.05, 16) * (P.q_max - P.q_min) / 20
        m = evaluate_model(P, q, a_true if k % 2 else P.a_nominal)
        res = _same_step(fused, plain, m, _targets(rng, m, axis=k % 3 == 0))
        active += res.iterations > 0
    assert fused.qp.solves == 60 and active > 0  # some steps had rows active: the working set ran


def test_a_rig_view_and_a_violated_row_take_the_same_retry():
    """A rig's cone and band (other constants in the kernel), and a joint far past its limit, whose
    recovery needs more than the velocity cap: both paths fail, retry with the row held, agree."""
    fused, plain = _pair(ViewLimits(theta_safe=np.deg2rad(0.8), focus_distance=0.30, focus_band=0.004))
    q = Q0.copy()
    q[0] = P.q_min[0] - 1.0  # rad past its limit: η h asks ≈ 1 rad/s back, the cap is 0.1
    m = evaluate_model(P, q, P.a_nominal)
    target = TaskTarget(m.translation(0), m.pose(0)[:4], np.zeros(3), m.translation(1), np.zeros(3))
    res = _same_step(fused, plain, m, target)
    assert fused.retries == plain.retries == 1 and res.relaxed and res.status == "solved"
    assert fused.last_minima()[0] == ("joint_limits", float(q[0] - P.q_min[0]))  # the violated row


def test_only_the_default_set_in_its_order_is_fused():
    cons = default_constraints(P)
    assert TaskController(P, cons)._fused is not None
    assert TaskController(P, cons[::-1])._fused is None
    assert TaskController(P, cons[:-1])._fused is None
    assert TaskController(P, [])._fused is None
