"""Adapting a subset of the parameters (``--adapt``): masks, the reduced QP, and that the rest never moves."""

import numpy as np
import pytest

from controller.control.adaptation_subset import ADAPT_SUBSETS, ParameterSubset, adapted_mask
from controller.control.adaptive import AdaptiveController
from controller.control.measurement import Measurement
from controller.control.measurement_model import complementary_jacobian
from controller.control.scenario import Scenario, initial_configuration
from controller.control.trajectory import circle
from controller.experiment.run import ExperimentConfig, run_experiment
from controller.kinematics.camera import project
from controller.kinematics.model import evaluate_model
from controller.kinematics.platform import make_platform, mismatch

P = make_platform()


def _setup(seed, adapted=None):
    a_true = mismatch(seed, "typical", P)
    q = initial_configuration(P, a_true, [0.04, 0.0, 0.12])
    m = evaluate_model(P, q, P.a_nominal)
    sc = Scenario(circle(duration=10), m.pose(0)[:4].copy(), m.translation(1).copy())
    ctrl = AdaptiveController(P, P.a_nominal, sc, adapted=adapted)
    mt = evaluate_model(P, q, a_true)
    u, v = project(mt.pose(1), mt.translation(0))
    return ctrl, q, Measurement(u, v, 1.0, 0.0, q)


def test_named_masks_select_the_documented_parameters():
    assert ADAPT_SUBSETS == ("all", "r2", "r1", "camera")
    assert adapted_mask("all").sum() == 88
    assert np.array_equal(np.flatnonzero(adapted_mask("r2")), np.arange(44, 88))
    assert np.array_equal(np.flatnonzero(adapted_mask("r1")), np.arange(44))
    assert np.array_equal(np.flatnonzero(adapted_mask("camera")), np.arange(82, 88))  # R2's effector t, r
    with pytest.raises(ValueError, match="adapt must be one of"):
        adapted_mask("r3")


def test_subset_rejects_bad_masks_and_keeps_the_rows_it_needs():
    with pytest.raises(ValueError, match=r"shape \(88,\)"):
        ParameterSubset(np.ones(44, dtype=bool))
    with pytest.raises(ValueError, match=r"shape \(88,\)"):
        ParameterSubset(np.ones(88))
    with pytest.raises(ValueError, match="at least one"):
        ParameterSubset(np.zeros(88, dtype=bool))
    assert list(ParameterSubset(adapted_mask("r2")).eq_rows) == [3]
    assert list(ParameterSubset(adapted_mask("camera")).eq_rows) == [3]
    assert list(ParameterSubset(adapted_mask("r1")).eq_rows) == [0, 1, 2]
    # the rows dropped are exactly zero on the adapted columns, so N_a ȧ = 0 is the same constraint
    ctrl, q, _ = _setup(0)
    N = complementary_jacobian(evaluate_model(P, q, P.a_nominal, parameters=True))
    for name, dropped in (("r2", [0, 1, 2]), ("r1", [3])):
        assert np.all(N[np.ix_(dropped, np.flatnonzero(adapted_mask(name)))] == 0)


def test_reduce_and_expand_pick_the_adapted_columns_and_the_intrinsics():
    sub = ParameterSubset(adapted_mask("camera"))
    n = 88 + 3  # with the intrinsics' 3 columns
    H = np.arange(n * n, dtype=float).reshape(n, n)
    Hr, g, N, C, lyap, lb, ub = sub.reduce(H, np.arange(n), np.ones((4, n)), np.ones((2, n)), np.arange(n),
                                           -np.ones(n), np.ones(n))
    cols = [82, 83, 84, 85, 86, 87, 88, 89, 90]
    assert np.array_equal(Hr, H[np.ix_(cols, cols)]) and np.array_equal(g, cols) and N.shape == (1, 9)
    assert C.shape == (2, 9) and np.array_equal(lyap, cols) and lb.shape == ub.shape == (9,)
    d, W = np.arange(1.0, n + 1), np.arange(4.0 * n).reshape(4, n)
    dr, Wr, *rest = sub.reduce_low_rank(d, W, np.arange(n), np.ones((4, n)), np.ones((2, n)), np.arange(n),
                                        -np.ones(n), np.ones(n))
    assert np.array_equal(np.diag(dr) + Wr.T @ Wr, (np.diag(d) + W.T @ W)[np.ix_(cols, cols)])
    assert [np.shape(r) for r in rest] == [(9,), (1, 9), (2, 9), (9,), (9,), (9,)]
    z = sub.expand(np.arange(1.0, 10.0), n)
    assert np.array_equal(np.flatnonzero(z), cols) and z[90] == 9.0


@pytest.mark.parametrize("name", ["r2", "camera"])
def test_parameters_not_adapted_do_not_move_and_the_invariants_hold(name):
    mask = adapted_mask(name)
    ctrl, q, m = _setup(2, mask)
    errors = []
    for k in range(15):
        assert ctrl.adapt(k / 32, q, m._replace(frame_t=k / 32))
        errors.append(ctrl.last_error_rad)
    assert np.array_equal(ctrl.a_hat[~mask], P.a_nominal[~mask])  # bit for bit
    assert np.abs(ctrl.a_hat[mask] - P.a_nominal[mask]).max() > 1e-5
    assert errors[-1] < 0.1 * errors[0]
    assert ctrl.equality_max < 1e-9 and ctrl.lyapunov_max <= 1e-12 and ctrl.qp.n == mask.sum()


def test_all_true_mask_is_the_default_controller_bit_for_bit():
    ref, q, m = _setup(1)
    masked, _, _ = _setup(1, np.ones(88, dtype=bool))
    assert masked.subset is None
    for k in range(5):
        ref.adapt(k / 32, q, m._replace(frame_t=k / 32))
        masked.adapt(k / 32, q, m._replace(frame_t=k / 32))
    assert np.array_equal(ref.a_hat, masked.a_hat) and not np.array_equal(ref.a_hat, P.a_nominal)


def test_subset_with_intrinsics_adaptation_moves_only_the_camera_and_the_intrinsics():
    mask = adapted_mask("camera")
    ctrl, q, m = _setup(3)
    ctrl.adapt_intrinsics()
    ctrl.set_adapted(mask)  # either order
    assert ctrl.qp.n == 6 + ctrl.intrinsics_estimate.n
    for k in range(5):
        assert ctrl.adapt(k / 32, q, m._replace(frame_t=k / 32))
    assert np.array_equal(ctrl.a_hat[~mask], P.a_nominal[~mask])


def test_experiment_adapt_camera_keeps_the_other_errors_and_reports_observability():
    r = run_experiment(ExperimentConfig(controller="adaptive", duration=2.0, seed=1, adapt="camera",
                                        observability_every=8, keep_series=False))
    start, end = r["parameter_error"]["start"], r["parameter_error"]["end"]
    for kind in start:
        if kind.startswith("camera"):
            assert end[kind] != start[kind]
        else:
            assert end[kind] == start[kind]
    assert r["adapt"] == "camera" and r["measurement_error_deg"]["end"] < 0.2 * r["measurement_error_deg"]["start"]
    o = r["observability"]
    assert o["columns"] == 6 and o["samples"] == -(-r["adaptation_updates"] // 8) and 2 <= o["rank"] <= 6
    with pytest.raises(ValueError, match="adapt must be one of"):
        ExperimentConfig(adapt="everything")
    with pytest.raises(ValueError, match="observability_every"):
        ExperimentConfig(observability_every=-1)


def _parse(*argv):
    import argparse

    from controller.cli.experiment import add_parser

    parser = argparse.ArgumentParser(prog="fovcam")
    add_parser(parser.add_subparsers())
    return parser.parse_args(["experiment", *argv])


def test_cli_adapt_needs_the_adaptive_controller_and_a_known_subset(capsys):
    args = _parse("--adapt", "r2")  # kinematic controller
    assert args.func(args) == 2 and "--adapt" in capsys.readouterr().err
    args = _parse("--controller", "adaptive", "--observability", "o.json", "--observability-every", "0")
    assert args.func(args) == 2 and "--observability-every" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        _parse("--controller", "adaptive", "--adapt", "wheels")
    assert e.value.code == 2 and "--adapt" in capsys.readouterr().err.strip().splitlines()[-1]
    assert _parse("--controller", "adaptive", "--adapt", "camera").adapt == "camera"


def test_observability_file_and_lines_also_for_a_rank_zero_run(tmp_path, capsys):
    import json

    from controller.cli.experiment import _write_observability

    o = {"rank": 0, "columns": 44, "rtol": 1e-6, "condition_observable": None, "visible": {"1px": {"rank": 0}},
         "groups": {"R1.dh_length": {"n": 16, "unobservable": 1.0, "observable_dims": 0}}}
    results = [{"seed": 3, "adapt": "r1", "mismatch_scale": 1.0, "observability": o}, {"seed": 3, "adapt": "all"}]
    _write_observability(results, tmp_path / "o.json")
    line = capsys.readouterr().out.strip()
    assert line.startswith("observability seed   3 adapt r1: rank 0/44") and "unobservable: R1.dh_length" in line
    runs = json.loads((tmp_path / "o.json").read_text())["runs"]
    assert len(runs) == 1 and runs[0]["seed"] == 3 and "observability" not in results[0]
