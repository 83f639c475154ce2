"""Sensitivity study: the new disturbance knobs (outliers, camera vibration, tracker rate), the study's
statistics on a fake runner, and the CLI's one-line errors. Nothing here simulates more than 2 s."""

import math

import numpy as np
import pytest

from controller.cli import build_parser, main
from controller.control.scenario import initial_configuration
from controller.experiment.run import ExperimentConfig, run_experiment
from controller.experiment.study import AXES, breaking_points, run_study, study_configs, t_quantile_975
from controller.kinematics import camera
from controller.kinematics.model import evaluate_model
from controller.sim.measurement import MeasurementPipeline, PipelineOptions, oracle_tracker
from controller.sim.platform import SimPlatform
from controller.sim.setup import sim_setup
from controller.sim.vibration import CameraVibration, VibratedModel

K = camera.DEFAULT_INTRINSICS


def _poll_all(options, tracker, n, seed=3):
    pipe = MeasurementPipeline(options, tracker, seed=seed)
    out = [pipe.poll(k / options.rate_hz, np.zeros(16), lambda: None) for k in range(n)]
    return pipe, [m for m in out if m is not None]


# -- outliers --------------------------------------------------------------------------------------
def test_outliers_report_confident_pixels_anywhere_in_the_image_at_the_given_rate():
    n, rate = 4000, 0.2
    pipe, meas = _poll_all(PipelineOptions(outliers=rate), lambda _: (10.0, -5.0, 0.7), n)
    wrong = [m for m in meas if (m.u, m.v) != (10.0, -5.0)]
    assert len(meas) == n and pipe.false_detections == len(wrong)
    assert abs(len(wrong) / n - rate) < 4 * math.sqrt(rate * (1 - rate) / n)  # 4 σ of a binomial
    assert all(m.confidence == 1.0 and camera.in_image((m.u, m.v), K) for m in wrong)
    u = np.array([m.u for m in wrong])
    v = np.array([m.v for m in wrong])  # uniform over the image: std = size / √12
    assert np.std(u) == pytest.approx(K.width / math.sqrt(12), rel=0.1)
    assert np.std(v) == pytest.approx(K.height / math.sqrt(12), rel=0.1)
    assert all(m.confidence == 0.7 for m in meas if (m.u, m.v) == (10.0, -5.0))


def test_no_outliers_draws_exactly_what_the_pipeline_drew_before():
    """outliers = 0 takes no random draw: dropout then noise, in the order of the original pipeline."""
    o = PipelineOptions(pixel_noise=2.0, dropout=0.3)
    _, meas = _poll_all(o, lambda _: (1.0, 2.0, 1.0), 200, seed=5)
    rng = np.random.default_rng(5)
    expected = []
    for _ in range(200):
        if rng.random() >= 0.3:
            expected.append((1.0 + rng.normal(0, 2.0), 2.0 + rng.normal(0, 2.0)))
    assert [(m.u, m.v) for m in meas] == expected


@pytest.mark.parametrize("value", [-0.1, 1.5, float("nan")])
def test_outlier_rate_outside_0_1_is_refused_in_one_line(value):
    with pytest.raises(ValueError, match=r"^outliers must be in \[0, 1\]"):
        PipelineOptions(outliers=value)


# -- vibration -------------------------------------------------------------------------------------
def _start(seed=0):
    """The experiment's set-up and start configuration (the tip centred in the camera)."""
    s = sim_setup(seed, "typical")
    return s, initial_configuration(s.platform, s.a_true, s.circle(duration=30.0).position[0], s.q_guess)


@pytest.fixture(scope="module")
def sim():
    s, q0 = _start()
    return SimPlatform(s.platform, s.a_true, q0, vibration=CameraVibration(amplitude_m=0.2e-3, frequency_hz=10.0))


def test_vibration_moves_the_true_camera_by_its_amplitude_at_its_frequency(sim):
    true = sim.true_model()
    R = true.rotation_matrix(1)
    t = np.linspace(0, 0.2, 401)  # two periods at 10 Hz
    d = np.array([sim.viewed_model(ti).translation(1) - true.translation(1) for ti in t])
    along = d @ R[:, 0]  # the camera's x axis
    assert np.max(np.abs(along)) == pytest.approx(0.2e-3, rel=1e-6)
    assert np.allclose(d, np.outer(along, R[:, 0]), atol=1e-15)  # along that axis only
    assert np.allclose(along, 0.2e-3 * np.sin(2 * np.pi * 10.0 * t), atol=1e-15)
    assert np.allclose(sim.viewed_model(0.0137).translation(1), sim.viewed_model(0.1137).translation(1), atol=1e-15)
    v = sim.viewed_model(0.025)  # a crest: the tip, the camera's rotation and R1 do not move
    assert np.array_equal(v.translation(0), true.translation(0))
    assert np.array_equal(v.rotation_matrix(1), R)
    with pytest.raises(NotImplementedError):
        v.pose(1)


def test_the_oracle_sees_the_vibration_as_image_motion(sim):
    true = sim.true_model()
    p_c = camera.camera_point(true.rotation_matrix(1), true.translation(1), true.translation(0))
    u0, v0 = camera.project_camera(p_c)
    u1, v1 = oracle_tracker(sim.viewed_model(0.025))[:2]  # camera +0.2 mm along x: the tip moves −x in the image
    assert u1 - u0 == pytest.approx(-K.fx * 0.2e-3 / -p_c[2], rel=1e-3) and v1 == pytest.approx(v0, abs=1e-3)


def test_no_vibration_is_the_true_model_itself():
    s, q0 = _start()
    plain = SimPlatform(s.platform, s.a_true, q0)
    assert plain.viewed_model(0.3) is plain.true_model()
    m = evaluate_model(s.platform, q0, s.a_true)
    assert np.array_equal(VibratedModel(m, np.zeros(3)).translation(1), m.translation(1))


@pytest.mark.parametrize("kw, field", [({"amplitude_m": 0.01}, "vibration amplitude"),
                                       ({"amplitude_m": -1e-4}, "vibration amplitude"),
                                       ({"frequency_hz": 0.0}, "vibration frequency"),
                                       ({"frequency_hz": 500.0}, "vibration frequency")])
def test_bad_vibration_is_refused_naming_the_field_and_limit(kw, field):
    with pytest.raises(ValueError, match=rf"^{field} must be in .* got"):
        CameraVibration(**kw)
    cfg_kw = {"vibration_m": kw.get("amplitude_m", 1e-4), "vibration_hz": kw.get("frequency_hz", 10.0)}
    with pytest.raises(ValueError, match=field):
        ExperimentConfig(**cfg_kw)


def test_tracker_rate_above_the_control_rate_is_refused():
    with pytest.raises(ValueError, match=r"tracker rate must be at most the control rate 250 Hz"):
        ExperimentConfig(pipeline=PipelineOptions(rate_hz=300.0))


def test_a_short_run_reports_false_detections_and_its_tracker_rate():
    r = run_experiment(ExperimentConfig(controller="adaptive", duration=2.0, seed=1, keep_series=False,
                                        pipeline=PipelineOptions(rate_hz=16.0, outliers=0.5),
                                        vibration_m=0.1e-3, vibration_hz=15.0))
    p = r["pipeline"]
    assert p["frames"] == 32 and 6 <= p["false_detections"] <= 26  # 16 Hz × 2 s; Binomial(32, 0.5) ± 3.5 σ
    assert p["outliers"] == 0.5 and r["vibration_m"] == 0.1e-3 and r["vibration_hz"] == 15.0


def test_experiment_flags_reach_the_config():
    from controller.cli.experiment import _config

    args = build_parser().parse_args(["experiment", "--outliers", "0.05", "--vibration-mm", "0.2",
                                      "--vibration-hz", "15", "--tracker-rate", "16"])
    cfg = _config(args, "adaptive", 3, False)
    assert (cfg.pipeline.outliers, cfg.pipeline.rate_hz, cfg.vibration_m, cfg.vibration_hz) == (0.05, 16.0, 2e-4, 15.0)
    default = _config(build_parser().parse_args(["experiment"]), "adaptive", 3, False)
    assert default == ExperimentConfig(controller="adaptive", seed=3, keep_series=False)


# -- the study's statistics --------------------------------------------------------------------------
def _fake(cfg):
    """duration_ratio = 1 − noise/10 − seed/100 (adaptive) or 0.9 − seed/100 (kinematic, blind to the tracker);
    max deviation = noise − 0.5 + seed/10 (adaptive) or 0.2 + seed/10 (kinematic)."""
    noise = cfg.pipeline.pixel_noise
    adaptive = cfg.controller == "adaptive"
    return {"controller": cfg.controller, "seed": cfg.seed, "duration_ratio": (1.0 - noise / 10 if adaptive else 0.9)
            - cfg.seed / 100, "max_deviation_deg": (noise - 0.5 if adaptive else 0.2) + cfg.seed / 10}


def test_summary_gives_mean_min_and_the_t_interval_of_the_mean():
    res = run_study("noise", [0, 1, 2], seeds=5, duration=1.0, runner=_fake)
    assert len(res["runs"]) == 30 and res["values"] == [0, 1, 2]
    s = {(r["value"], r["controller"]): r for r in res["summary"]}
    ratio = s[(2.0, "adaptive")]["duration_ratio"]
    x = 0.8 - np.arange(5) / 100
    half = 2.776 * np.std(x, ddof=1) / math.sqrt(5)
    assert ratio["mean"] == pytest.approx(0.78) and ratio["min"] == pytest.approx(0.76) and ratio["n"] == 5
    assert ratio["ci95"] == pytest.approx([0.78 - half, 0.78 + half])
    dev = s[(1.0, "kinematic")]["max_deviation_deg"]
    assert dev["mean"] == pytest.approx(0.4) and dev["max"] == pytest.approx(0.6)
    dev = s[(1.0, "adaptive")]["max_deviation_deg"]
    assert dev["mean"] == pytest.approx(0.7) and dev["max"] == pytest.approx(0.9)
    assert s[(0.0, "kinematic")]["seeds"] == [0, 1, 2, 3, 4]
    # adaptive 0.98, 0.88, 0.78 vs kinematic 0.88: below 90 % from 1 px, below kinematic from 2 px
    assert res["breaks"] == {"threshold": 0.9, "adaptive_below_threshold": 1.0, "adaptive_below_kinematic": 2.0}


def test_breaking_points_are_none_when_the_method_holds():
    summary = [{"value": v, "controller": c, "duration_ratio": {"mean": 0.99}} for v in (1, 2) for c in
               ("kinematic", "adaptive")]
    assert breaking_points(summary)["adaptive_below_threshold"] is None
    assert breaking_points(summary)["adaptive_below_kinematic"] is None


def test_t_quantiles():
    assert t_quantile_975(4) == 2.776 and t_quantile_975(1) == 12.706
    assert t_quantile_975(60) == pytest.approx(2.000, abs=2e-3) and t_quantile_975(1000) == pytest.approx(1.962, abs=1e-3)


def test_every_axis_maps_its_values_onto_the_experiment():
    get = {"noise": lambda c: c.pipeline.pixel_noise, "latency": lambda c: c.pipeline.latency_s * 1e3,
           "dropout": lambda c: c.pipeline.dropout, "outliers": lambda c: c.pipeline.outliers,
           "mismatch": lambda c: c.mismatch_scale, "vibration": lambda c: c.vibration_m * 1e3,
           "vibration-hz": lambda c: c.vibration_hz, "rate": lambda c: c.pipeline.rate_hz}
    assert set(get) == set(AXES)
    for name, axis in AXES.items():
        grid = study_configs(name, axis.default, seeds=2, duration=5.0)
        assert len(grid) == 4 * len(axis.default)
        assert all(get[name](c) == pytest.approx(v) and c.duration == 5.0 and not c.keep_series for v, c in grid)


# -- the CLI -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("argv, words", [
    (["--axis", "noise", "--values", "-1"], ["--values", "pixel noise", "≥ 0"]),
    (["--axis", "dropout", "--values", "0.2,1"], ["--values", "dropout", "[0, 1)"]),
    (["--axis", "vibration", "--values", "9"], ["--values", "vibration amplitude", "0.005"]),
    (["--axis", "rate", "--values", "500"], ["--values", "tracker rate", "250"]),
    (["--axis", "noise", "--seeds", "0"], ["--seeds", "≥ 1"]),
    (["--axis", "noise", "--values", "a,b"], ["--values", "numbers"]),
    (["--axis", "wind"], ["--axis", "invalid choice"]),
    (["--axis", "all", "--values", "1"], ["--values", "all"]),
])
def test_cli_errors_are_one_line_naming_the_flag(argv, words, capsys):
    try:
        rc = main(["study", *argv])
    except SystemExit as e:
        rc = e.code
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and all(w in err[-1] for w in words), err


def test_cli_writes_json_and_figure(tmp_path, monkeypatch, capsys):
    import json

    import controller.experiment.run as run_mod

    monkeypatch.setattr(run_mod, "run_experiment", _fake)
    rc = main(["study", "--axis", "noise", "--values", "0,2", "--seeds", "3", "--duration", "1",
               "--json", str(tmp_path / "s.json"), "--plot", str(tmp_path / "s.png")])
    assert rc == 0
    d = json.loads((tmp_path / "s.json").read_text())
    assert d["axis"] == "noise" and len(d["summary"]) == 4 and d["label"] == "tracker noise σ [px]"
    assert (tmp_path / "s.png").stat().st_size > 10_000
    assert "adaptive mean below 90 % at 2.0" in capsys.readouterr().out


def test_kinematic_runs_that_differ_only_in_the_tracker_run_once():
    calls = []

    def counting(cfg):
        calls.append(cfg)
        return _fake(cfg)

    res = run_study("noise", [0, 1, 2], seeds=2, duration=1.0, runner=counting)
    assert sum(c.controller == "kinematic" for c in calls) == 2 and sum(c.controller == "adaptive" for c in calls) == 6
    kin = [r for r in res["runs"] if r["controller"] == "kinematic"]
    assert [r.get("reused", False) for r in kin] == [False, False, True, True, True, True]
    assert len(res["summary"]) == 6


def test_the_kinematic_controller_does_not_read_the_camera():
    """What reuse_key relies on: a kinematic run with a bad tracker is the run with a perfect one (to 1e-3°:
    repeated runs in one process differ by ~1e-4° in max deviation with no change at all, e.g. 0.78609 vs
    0.78598 for this one: the QP solver's rounding, not the tracker)."""
    cfg = ExperimentConfig(duration=1.0, seed=2, keep_series=False)
    bad = PipelineOptions(rate_hz=8.0, latency_s=0.1, pixel_noise=8.0, dropout=0.5, outliers=0.3)
    a, b = run_experiment(cfg), run_experiment(ExperimentConfig(duration=1.0, seed=2, keep_series=False, pipeline=bad))
    for k in ("duration_ratio", "max_deviation_deg", "estimated_fov_kept"):
        assert a[k] == pytest.approx(b[k], abs=1e-3), k


def test_cli_axis_all_writes_one_json_per_axis(tmp_path, monkeypatch):
    import json

    import controller.experiment.run as run_mod

    monkeypatch.setattr(run_mod, "run_experiment", _fake)
    assert main(["study", "--axis", "all", "--seeds", "1", "--duration", "1", "--json", str(tmp_path / "s.json")]) == 0
    for name, axis in AXES.items():
        d = json.loads((tmp_path / f"s-{name}.json").read_text())
        assert d["axis"] == name and d["values"] == [float(v) for v in axis.default]
