"""Rig files in the simulation and the experiment: rigs/paper.toml gives today's numbers, --rig plumbing."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from controller.control.adaptive import AdaptiveController
from controller.control.scenario import Scenario
from controller.control.trajectory import Trajectory, Workspace, circle
from controller.experiment.run import ExperimentConfig, run_experiment
from controller.kinematics.platform import MISMATCH_PROFILES, make_platform, mismatch, parameter_bounds
from controller.rig import RigFileError, load_rig, mismatch_from_rig, prior_half_widths
from controller.settings import SettingsError, from_env
from controller.sim.setup import check_rig, sim_setup
from controller.sim.world import SimWorld

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "rigs" / "paper.toml"
VOLATILE = {"wall_s", "realtime_factor", "cycle_ms", "rig"}  # timings, and the rig's name


@pytest.mark.parametrize("profile", sorted(MISMATCH_PROFILES))
def test_mismatch_from_the_paper_rig_is_todays_mismatch_bit_for_bit(profile):
    rig = load_rig(PAPER)
    for seed in range(20):
        assert np.array_equal(mismatch_from_rig(seed, rig, profile), mismatch(seed, profile))


def test_paper_rig_prior_is_the_typical_profile():
    rig, P = load_rig(PAPER), make_platform()
    s, ref = sim_setup(3, "typical", PAPER), sim_setup(3, "typical")
    assert ref.prior is None and ref.rig is None
    lo, hi = parameter_bounds(P)
    a_min, a_max, sigma = s.prior
    assert np.array_equal(a_min, lo) and np.array_equal(a_max, hi)
    assert np.array_equal(sigma, prior_half_widths(rig))
    scen = Scenario(Trajectory(np.array([0.0, 1.0]), np.zeros((2, 3))), np.array([1.0, 0, 0, 0]), np.zeros(3))
    a, b = AdaptiveController(P, P.a_nominal, scen), AdaptiveController(P, P.a_nominal, scen, prior=s.prior)
    assert np.array_equal(a.a_min, b.a_min) and np.array_equal(a.a_max, b.a_max)
    assert np.array_equal(a.Lambda2, b.Lambda2)  # Λ_a from σ: the same damping
    assert s.workspace == Workspace() and np.array_equal(s.circle(60.0).position, circle(duration=60.0).position)
    assert np.array_equal(s.a_true, ref.a_true) and np.array_equal(s.platform.a_nominal, ref.platform.a_nominal)


def test_sim_world_on_the_paper_rig_starts_where_it_did():
    w, ref = SimWorld(2, "typical", rig=PAPER), SimWorld(2, "typical")
    assert np.array_equal(w.a_true, ref.a_true) and np.array_equal(w.start_tip, ref.start_tip)
    assert np.array_equal(w.start_tip, [0.04, 0.0, 0.12])
    assert np.array_equal(w.q0, ref.q0)


def _same(a, b, path="") -> None:
    """Equal, counts and flags exactly, floats to 1e-9 relative (or 1e-15 absolute: ~0 values such as the
    Lyapunov maximum). Two processes running the same experiment differ at round-off (with or without a
    rig: the default run against itself differs the same way), so floats are not compared bit for bit."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), path
        for k in a:
            _same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, float) and not isinstance(b, bool):
        assert isinstance(b, (int, float)) and abs(a - b) <= max(1e-9 * abs(b), 1e-15), (path, a, b)
    else:
        assert a == b, (path, a, b)


def test_experiment_on_the_paper_rig_gives_the_same_metrics_as_without():
    """``fovcam experiment --rig rigs/paper.toml`` (5 s, seed 0, adaptive) = ``run_experiment`` without a rig."""
    out = Path(__file__).parent / "_paper_rig_run.json"
    try:
        r = subprocess.run([sys.executable, "-m", "controller.cli", "experiment", "--rig", str(PAPER), "--controller",
                            "adaptive", "--duration", "5", "--seed", "0", "--json", str(out)],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        with_rig = json.loads(out.read_text())
    finally:
        out.unlink(missing_ok=True)
    ref = json.loads(json.dumps(run_experiment(ExperimentConfig(controller="adaptive", duration=5.0, seed=0,
                                                                keep_series=False)), default=float))
    assert with_rig["rig"] == "paper" and ref["rig"] is None
    assert set(with_rig) == set(ref)
    _same({k: v for k, v in with_rig.items() if k not in VOLATILE}, {k: v for k, v in ref.items() if k not in VOLATILE})
    assert ref["duration_ratio"] == 1.0 and ref["adaptation_updates"] > 100  # the run did something


# -- bad rig files and the settings ---------------------------------------------------------------
@pytest.fixture
def rig_dir(tmp_path):
    d = tmp_path / "rigs"
    for sub in ("robots", "cameras"):
        shutil.copytree(ROOT / "rigs" / sub, d / sub)
    (d / "paper.toml").write_text(PAPER.read_text().replace('tracker_weights = "../controller/tracker/weights/lite.pt"\n',
                                                            ""))
    return d


def _edit(path: Path, old: str, new: str) -> Path:
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize("old, new, what", [
    ("circle_z_m = 0.12", "circle_z_m = 0.25",
     "workspace.circle_z_m: = 0.25 is outside [z_min_m, z_max_m] = [0.1, 0.2]"),
    ("circle_z_m = 0.12", "circle_z_m = 0.12\ncircle_radius_m = 0.09",
     "workspace.circle_radius_m: = 0.09 exceeds the workspace radius_m = 0.08"),
    ('mount = { yaw_deg = -90.0, z_m = 0.0 }', 'mount = { yaw_deg = -90.0, z_m = 0.0 }\nhome_deg = [0.0, 30.0]',
     "branches.drill.home_deg: has 2 entries, expected 6"),
])
def test_bad_rig_keys_are_one_line(rig_dir, old, new, what):
    path = _edit(rig_dir / "paper.toml", old, new)
    with pytest.raises(RigFileError) as e:
        check_rig(path)
    assert str(e.value).startswith(f"{path}: {what}") and "\n" not in str(e.value)


def test_circle_defaults_and_home(rig_dir):
    path = rig_dir / "paper.toml"
    path.write_text("\n".join(line for line in path.read_text().splitlines() if not line.startswith("circle_z_m")))
    _edit(path, 'mount = { yaw_deg = -90.0, z_m = 0.0 }', 'mount = { yaw_deg = -90.0, z_m = 0.0 }\n'
          'home_deg = [0.0, 30.0, 100.0, 0.0, 50.0, 0.0]')
    rig = load_rig(path)
    assert rig.workspace.circle_z_m == 0.1 + 0.02 and rig.workspace.circle_radius_m == 0.04
    assert np.array_equal(rig.r1.home, np.deg2rad([0.0, 30.0, 100.0, 0.0, 50.0, 0.0])) and rig.r2.home is None


def test_settings_rig_flag_and_env(rig_dir):
    assert from_env({"FOVCAM_RIG": str(PAPER)}).rig == PAPER
    assert from_env({}).rig is None
    bad = _edit(rig_dir / "paper.toml", "top_z_m = 0.10", "top_z_m = 'high'")
    with pytest.raises(SettingsError) as e:
        from_env({"FOVCAM_RIG": str(bad)})
    assert str(e.value) == f"FOVCAM_RIG={str(bad)!r}: {bad}: stage.top_z_m: expected a number, got a string"


@pytest.mark.parametrize("command", [["experiment", "--duration", "1"], ["controller", "--sim", "--duration", "1"]])
def test_cli_bad_rig_exits_2_with_one_line(tmp_path, command):
    r = subprocess.run([sys.executable, "-m", "controller.cli", *command, "--rig", str(tmp_path / "none.toml")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].endswith(f"{tmp_path / 'none.toml'}: no such file"), r.stderr


def test_mismatch_scale_scales_the_draws_and_the_prior_alike_with_and_without_a_rig():
    """× 2: the same draws twice as far from nominal, the bounds and σ twice as wide; the paper's rig
    file and no rig give the same set-up; a scale outside (0, 10] is refused naming it."""
    from controller.sim.setup import sim_setup

    one, two, rig_two = sim_setup(3), sim_setup(3, scale=2.0), sim_setup(3, rig=PAPER, scale=2.0)
    a0 = one.platform.a_nominal
    np.testing.assert_allclose(two.a_true - a0, 2.0 * (one.a_true - a0), atol=1e-15)
    np.testing.assert_allclose(rig_two.a_true, two.a_true, atol=1e-15)
    lo, hi, sigma = two.prior
    np.testing.assert_allclose(rig_two.prior[0], lo, atol=1e-15)
    np.testing.assert_allclose(rig_two.prior[2], sigma, atol=1e-15)
    assert np.all(lo <= two.a_true) and np.all(two.a_true <= hi)  # the truth stays inside the widened bounds
    assert one.prior is None  # × 1: the profile's own prior, as before
    with pytest.raises(ValueError, match=r"mismatch scale must be in \(0, 10\], got 12"):
        sim_setup(3, scale=12.0)
