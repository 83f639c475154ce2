"""Observability of the parameters: rank of stacked Jacobians, the unit-line bound, the R1 null space."""

import numpy as np
import pytest

from controller.control.measurement_model import complementary_jacobian, estimated_line, measurement_jacobian
from controller.control.observability import (
    analyse,
    parameter_groups,
    projected_measurement_jacobian,
    run_observability,
    stacked_jacobian,
)
from controller.control.scenario import initial_configuration
from controller.kinematics.model import evaluate_model
from controller.kinematics.platform import make_platform, mismatch

P = make_platform()


def _q(seed, tip=(0.04, 0.0, 0.12)):
    return initial_configuration(P, mismatch(seed, "typical", P), list(tip))


def test_hand_built_stack_has_its_rank_and_its_dead_group_is_unobservable():
    rng = np.random.default_rng(0)
    J = rng.normal(size=(40, 4)) @ rng.normal(size=(4, 10))  # rank 4 on 10 columns
    J[:, 8:] = 0.0  # group "dead": two columns nothing sees
    labels = np.array(["a"] * 4 + ["b"] * 4 + ["dead"] * 2)
    out = analyse(J, labels)
    assert out["rank"] == 4 and out["nullity"] == 6 and out["columns"] == 10
    assert out["groups"]["dead"] == {"n": 2, "unobservable": pytest.approx(1.0), "observable_dims": 0}
    assert 0 < out["groups"]["a"]["unobservable"] < 1 and out["groups"]["a"]["observable_dims"] == 4
    # shares over all columns sum to the nullity (the null basis is orthonormal)
    total = sum(g["n"] * g["unobservable"] for g in out["groups"].values())
    assert total == pytest.approx(6.0)
    s = np.array(out["singular_values"])
    assert out["condition_observable"] == pytest.approx(s[0] / s[3])
    assert out["rank_at"]["1e-12"] == 4
    diag = analyse(np.diag([1.0, 1e-2, 1e-4]), np.array(["x", "y", "z"]), rtol=1e-3)
    assert diag["rank"] == 2 and diag["groups"]["z"]["unobservable"] == pytest.approx(1.0)
    assert analyse(np.diag([1.0, 1e-2, 1e-4]), np.array(["x", "y", "z"]), atol=1e-5)["rank"] == 3
    assert analyse(1e-17 * J, labels, floor=1e-12)["rank"] == 0  # round-off only: nothing observable
    with pytest.raises(ValueError, match="labels"):
        analyse(J, labels[:3])
    with pytest.raises(ValueError, match="rtol"):
        analyse(J, labels, rtol=0)


def test_groups_name_branch_and_kind_with_camera_and_drill_effectors():
    g = parameter_groups()
    assert g.shape == (88,)
    assert g[0] == "R1.base_translation" and g[43] == "R1.drill_rotation"
    assert list(g[82:88]) == ["R2.camera_translation"] * 3 + ["R2.camera_rotation"] * 3
    assert (g == "R2.dh_length").sum() == 16 and (g == "R1.dh_angle").sum() == 16


@pytest.mark.parametrize("seed", [0, 4])
def test_projected_jacobian_matches_finite_differences_along_null_of_N(seed):
    q, a = _q(seed), P.a_nominal
    m = evaluate_model(P, q, a, parameters=True)
    N = complementary_jacobian(m)
    JP = projected_measurement_jacobian(measurement_jacobian(m), N)
    w = np.random.default_rng(seed).normal(size=88) * 1e-3
    v = w - np.linalg.pinv(N) @ (N @ w)  # an admissible parameter direction
    assert np.abs(N @ v).max() < 1e-12
    h = 1e-4
    fd = (estimated_line(evaluate_model(P, q, a + h * v))[0] - estimated_line(evaluate_model(P, q, a - h * v))[0]) / (2 * h)
    assert np.abs(JP @ w - fd).max() < 1e-7 * max(1.0, np.abs(fd).max())


def test_one_measurement_has_rank_at_most_two_and_R1_is_invisible():
    q = _q(1)
    J = stacked_jacobian(P, [(q, P.a_nominal)])
    s = np.linalg.svd(J, compute_uv=False)
    assert s[1] > 1e-6 * s[0] and s[2] < 1e-12 * s[0]  # a unit line: 2 degrees of freedom
    assert np.abs(J[0]).max() < 1e-15  # ŷ is a pure quaternion: no scalar row
    y = estimated_line(evaluate_model(P, q, P.a_nominal))[0]
    assert np.abs(y @ J).max() < 1e-12  # ŷ · ŷ̇ = 0 (unit norm)
    # J_ŷ,a1 = M J_t1,a and N_a,1 = J_t1,a: R1's parameters never reach the line once the tip is held
    assert np.abs(J[:, :44]).max() < 1e-14


def test_run_of_poses_stacks_to_more_than_two_and_reports_per_group():
    samples = [(_q(0, (0.04 * np.cos(t), 0.04 * np.sin(t), 0.12)), P.a_nominal) for t in np.linspace(0, 2, 5)]
    sigma = np.full(88, 1e-3)
    out = run_observability(P, samples, sigma=sigma, focal_px=39000.0)
    assert out["samples"] == 5 and out["rows"] == 20 and out["columns"] == 88 and out["scaled_by_sigma"]
    assert 2 < out["rank"] <= 10
    for g, v in out["groups"].items():
        if g.startswith("R1."):
            assert v["unobservable"] == pytest.approx(1.0) and v["observable_dims"] == 0
    assert out["visible"]["1px"]["rank"] <= out["visible"]["0.1px"]["rank"] <= out["rank"]
    r1 = run_observability(P, samples, mask=np.arange(88) < 44, sigma=sigma)
    assert r1["rank"] == 0 and r1["condition_observable"] is None  # R1 alone: nothing the camera sees
    masked = run_observability(P, samples, mask=np.arange(88) >= 82, sigma=sigma)
    assert masked["columns"] == 6 and set(masked["groups"]) == {"R2.camera_translation", "R2.camera_rotation"}
    with pytest.raises(ValueError, match="samples"):
        stacked_jacobian(P, [])
