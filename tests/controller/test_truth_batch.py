"""A headless run's truth in one pass (``experiment._truth_kernels.true_views``, ``RunMetrics.add_truths``,
``AutoNeutralView.normalised_margins_over``) against the per-tick path it replaces: the same bits."""

import math

import numpy as np

from controller.control.constraints import collision_spec
from controller.control.fov_metrics import RunMetrics
from controller.control.neutral_view import AutoNeutralView
from controller.control.scenario import initial_configuration
from controller.experiment._truth_kernels import true_views
from controller.experiment.run import ExperimentConfig, _chain_spec, run_experiment
from controller.kinematics import camera
from controller.kinematics.model import evaluate_model
from controller.kinematics.platform import make_platform, mismatch

P = make_platform()
A = mismatch(5, "typical", P)
Q0 = initial_configuration(P, A, [0.04, 0.0, 0.12])
K = camera.Intrinsics(fx=4100.0, fy=4050.0, cx=960.0, cy=540.0, width=1920, height=1080)


def _qs(n=200, seed=0):
    rng = np.random.default_rng(seed)
    qs = Q0 + rng.normal(0, 0.03, (n, 16)) * (P.q_max - P.q_min) / 10
    return qs


def test_true_views_are_the_per_tick_numbers():
    qs, spec = _qs(), collision_spec(P)
    p_c, dist, ang, u, v, h = true_views(qs, A, *_chain_spec(P), spec, K.fx, K.fy)
    for k, q in enumerate(qs):
        m = evaluate_model(P, q, A)
        pc = camera.camera_point(m.rotation_matrix(1), m.translation(1), m.translation(0))
        assert np.array_equal(p_c[k], pc)
        assert dist[k] == math.sqrt(float(pc @ pc)) and ang[k] == camera.angle_of(pc)
        uv = camera.project_camera(pc, K)
        assert (uv is None and np.isnan(u[k])) or (u[k], v[k]) == uv
        assert np.array_equal(h[k], m.collision_rows(spec)[0])


def test_a_run_of_truths_gives_the_per_tick_metrics_and_series():
    qs, spec = _qs(seed=1), collision_spec(P)
    est = [evaluate_model(P, q + 1e-3, P.a_nominal) for q in qs]
    per_tick, batch = RunMetrics(intrinsics=K), RunMetrics(intrinsics=K)
    probe = AutoNeutralView(P, camera.FOCUS_DISTANCE_M)
    margins: dict = {}
    for k, q in enumerate(qs):
        m = evaluate_model(P, q, A)
        h = m.collision_rows(spec)[0]
        minima = [("fov", float(k % 7) - 3.0)]
        per_tick.add(0.004 * k, m, est[k], "solved" if k % 50 else "failed", minima, h, 1e-4)
        batch.add_controller(0.004 * k, est[k], "solved" if k % 50 else "failed", minima, 1e-4)
        for f, x in probe.normalised_margins(m, h).items():
            margins[f] = min(x, margins.get(f, math.inf))
    _, dist, ang, u, v, h = true_views(qs, A, *_chain_spec(P), spec, K.fx, K.fy)
    batch.add_truths(u, v, ang, dist, h.min(axis=1) < 0)
    assert batch.summary() == per_tick.summary()
    assert batch.series.keys() == per_tick.series.keys()
    for key, values in per_tick.series.items():
        assert np.array_equal(np.array(batch.series[key]), np.array(values), equal_nan=True), key
    assert probe.normalised_margins_over(qs, h) == margins


def test_a_recorded_run_takes_the_per_tick_path_to_the_same_summary(tmp_path):
    """With a recorder the truth is evaluated each tick (the recording needs it); the summary is the same."""
    from controller.runtime.recording import Recorder

    cfg = ExperimentConfig(controller="adaptive", duration=2.0, seed=4, keep_series=False)
    plain = run_experiment(cfg)
    recorded = run_experiment(cfg, recorder=Recorder(tmp_path, run_id="r"))
    for key in ("duration_ratio", "max_deviation_deg", "estimated_fov_kept", "focus_kept", "min_constraint_margin",
                "collisions", "qp_failures", "r2_min_normalised_margin"):
        assert recorded[key] == plain[key], key
