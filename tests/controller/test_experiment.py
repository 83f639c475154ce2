"""Headless experiment: CLI contract, JSON keys, and the issue's measured claims (slow)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from controller.experiment.run import ExperimentConfig, run_experiment
from controller.sim.measurement import PipelineOptions

KEYS = {"controller", "seed", "duration_s", "rate_hz", "duration_ratio", "max_deviation_deg", "estimated_fov_kept",
        "min_constraint_margin", "collisions", "qp_failures", "cycle_ms", "realtime_factor"}


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "controller.cli", "experiment", *args],
                          capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("args, name", [(["--duration", "-1"], "--duration"), (["--controller", "magic"], "--controller"),
                                        (["--rate", "0"], "--rate"), (["--dropout", "1.5"], "--dropout"),
                                        (["--backgrounds", "skimage"], "--backgrounds")])
def test_bad_arguments_exit_nonzero_naming_the_argument(args, name):
    r = _cli(*args)
    assert r.returncode != 0
    assert name in r.stderr.strip().splitlines()[-1]


def test_cli_writes_json_with_the_documented_keys(tmp_path):
    out = tmp_path / "out.json"
    png = tmp_path / "out.png"
    r = _cli("--controller", "adaptive", "--duration", "2", "--seed", "1", "--json", str(out), "--plot", str(png))
    assert r.returncode == 0, r.stderr
    d = json.loads(out.read_text())
    assert KEYS <= set(d) and {"parameter_error", "measurement_error_deg", "adaptation_updates",
                               "rejected_measurements"} <= set(d)
    assert set(d["min_constraint_margin"]) == {"joint_limits", "stage", "robots", "fov", "focus"}
    assert png.stat().st_size > 10_000
    assert "adaptive" in r.stdout and "in FoV" in r.stdout


def _config(controller, seed, mismatch="typical", duration=60.0, **pipe):
    return ExperimentConfig(controller=controller, duration=duration, seed=seed, mismatch=mismatch,
                            pipeline=PipelineOptions(**pipe), keep_series=False)


@pytest.fixture(scope="module")
def runs_in_two():
    """Runs experiment configs in two spawned processes (this machine's two cores), in order: each run is
    deterministic in its seed, so a run's result does not depend on the process that ran it."""
    import multiprocessing as mp

    with mp.get_context("spawn").Pool(2) as pool:
        yield lambda cfgs: pool.map(run_experiment, cfgs, chunksize=1)


@pytest.mark.slow
def test_exact_model_keeps_everything(runs_in_two):
    for seed, r in enumerate(runs_in_two([_config("kinematic", s, mismatch="none") for s in range(5)])):
        assert r["duration_ratio"] >= 0.99, seed
        assert r["estimated_fov_kept"] == 1.0 and r["focus_kept"] == 1.0, seed
        assert r["collisions"] == 0 and r["qp_failures"] == 0, seed


@pytest.mark.slow
def test_adaptive_beats_kinematic_on_typical_mismatch(runs_in_two):
    seeds = range(10)
    rs = runs_in_two([_config(c, s) for c in ("kinematic", "adaptive") for s in seeds])
    kin, ada = rs[:len(seeds)], rs[len(seeds):]
    dr_k = np.array([r["duration_ratio"] for r in kin])
    dr_a = np.array([r["duration_ratio"] for r in ada])
    assert dr_a.mean() >= 0.99 and dr_a.min() >= 0.97
    assert max(r["max_deviation_deg"] for r in ada) <= 0.27
    assert dr_k.mean() < dr_a.mean() - 0.2  # "clearly lower"
    assert all(r["estimated_fov_kept"] >= 0.95 for r in kin)
    for r in ada:
        e = r["measurement_error_deg"]
        assert e["end"] <= 0.1 * e["start"]
        assert r["collisions"] == 0 and r["a_hat_within_bounds"]


@pytest.mark.slow
def test_adaptive_is_robust_to_noise_latency_and_dropouts(runs_in_two):
    rs = runs_in_two([_config("adaptive", s, pixel_noise=2.0, latency_s=0.03, dropout=0.05) for s in range(5)])
    assert np.mean([r["duration_ratio"] for r in rs]) >= 0.95


@pytest.mark.slow
def test_adaptation_does_not_hurt_an_exact_model():
    r = run_experiment(_config("adaptive", 0, mismatch="none"))
    assert r["duration_ratio"] >= 0.99
    end = r["parameter_error"]["end"]
    assert end["camera_rotation_deg"] < 0.05 and end["camera_translation_mm"] < 0.5


def test_recorded_experiment_reads_back_with_the_same_metrics(tmp_path):
    """A 60 s adaptive run (15 000 ticks): every channel has its expected count (±1 %), the metrics
    read back equal the experiment's, and ``fovcam runs show`` prints them."""
    from controller.runtime.recording import Recorder, read_run

    rec = Recorder(directory=tmp_path, run_id="exp")
    r = run_experiment(ExperimentConfig(controller="adaptive", duration=60, seed=2, keep_series=False), recorder=rec)
    run = read_run(tmp_path / "exp.mcap")
    ticks = int(60 * 250)
    pipe = r["pipeline"]
    measurements = pipe["frames"] - pipe["dropped"] - pipe["not_visible"]
    expected = {"/joint_states": ticks, "/fov_metrics": ticks, "/tip/pose_est": ticks / 5, "/tip/pose_true": ticks / 5,
                "/camera/pose": ticks / 5, "/tracker": measurements, "/params": r["adaptation_updates"]}
    assert run.complete
    assert measurements >= 0.99 * 60 * 32 and r["adaptation_updates"] >= 0.99 * measurements
    for channel, n in expected.items():
        assert abs(run.counts[channel] - n) <= 0.01 * n, (channel, run.counts[channel], n)
    for key in ("duration_ratio", "max_deviation_deg", "estimated_fov_kept", "collisions", "qp_failures"):
        assert run.metrics[key] == pytest.approx(r[key]), key
    out = subprocess.run([sys.executable, "-m", "controller.cli", "runs", "--dir", str(tmp_path), "show", "exp"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "duration_ratio" in out.stdout and "estimated_fov_kept" in out.stdout
