"""A rig camera's view limits (``[camera]`` focus_distance_m, focus_band_m, theta_safe) reach the controller:
the sim's start pose, the task's FoV cone and focus band, the experiment's metrics, the console's config and
the Foxglove recording; the paper's rig keeps the paper's limits bit for bit."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from controller.cli.stack import sim_core
from controller.control.constraints import FieldOfViewCone, FocusBand
from controller.experiment.run import ExperimentConfig, run_experiment
from controller.kinematics.camera import DEFAULT_VIEW, ViewLimits
from controller.kinematics.model import evaluate_model
from controller.rig import RigFileError, load_rig
from controller.sim.world import SimWorld
from tests.rig_variant import PAPER, paper_rig_variant

VIEW = ViewLimits(np.deg2rad(0.8), 0.30, 0.004)  # the test rig's: nearer, a thinner band, a wider cone


def _rig(folder: Path, focus="focus_distance_m = 0.30", band="focus_band_m = 0.004", theta="theta_safe_deg = 0.8"):
    return paper_rig_variant(folder / "near.toml", ("focus_distance_m = 0.405", focus), ("focus_band_m = 0.005", band),
                             ("theta_safe_deg = 0.55", theta))


@pytest.fixture
def near(tmp_path) -> Path:
    return _rig(tmp_path)


def test_the_rig_file_gives_the_view_limits(near):
    assert load_rig(near).camera.view == VIEW
    assert load_rig(PAPER).camera.view == DEFAULT_VIEW


@pytest.mark.parametrize("change, message", [
    ({"band": "focus_band_m = 0.4"}, "camera.focus_band_m: = 0.4 must be below focus_distance_m = 0.3"),
    ({"theta": "theta_safe_deg = 95"}, "camera.theta_safe_deg: must lie in (0, 90°)"),
])
def test_bad_view_limits_are_one_line(tmp_path, change, message):
    with pytest.raises(RigFileError) as e:
        load_rig(_rig(tmp_path, **change))
    assert str(e.value).endswith(message) and "\n" not in str(e.value)


def test_the_sim_starts_in_the_rigs_focus_and_the_task_keeps_its_cone_and_band(near):
    w = SimWorld(0, "typical", rig=near)
    m = evaluate_model(w.platform, w.q0, w.a_true)
    assert np.linalg.norm(m.translation(1) - m.translation(0)) == pytest.approx(0.30, abs=1e-6)  # the IK solve's tolerance
    core = sim_core(w, "kinematic")
    assert core.view == VIEW and core.scenario.focus_distance == 0.30
    fams = {type(c): c for c in core.ctrl.task.constraints}
    assert fams[FieldOfViewCone].theta_safe == VIEW.theta_safe
    assert (fams[FocusBand].distance, fams[FocusBand].band) == (0.30, 0.004)
    paper = sim_core(SimWorld(0, "typical"), "kinematic")
    assert paper.view == DEFAULT_VIEW and paper.scenario.focus_distance == 0.405


def test_the_experiment_on_the_rig_keeps_its_band(near):
    """The exact model, 6 s of the circle: the camera stays 0.30 ± 0.004 m from the tip (the paper's 0.405 m
    band would be 10 cm away) and the deviation is measured against the rig's θ_safe."""
    res = run_experiment(ExperimentConfig(controller="kinematic", duration=6.0, seed=0, mismatch="none",
                                          rig=str(near)))
    focus = np.asarray(res["series"]["focus_m"])
    assert res["focus_kept"] == 1.0 and np.abs(focus - 0.30).max() <= 0.004
    assert res["duration_ratio"] == 1.0 and res["max_deviation_deg"] < 0.0


def test_the_console_config_and_the_recording_use_the_rigs_limits(near, tmp_path):
    from controller.foxglove.channels import FOV_FIELDS
    from controller.foxglove.view import RunView, row
    from controller.runtime.recording import Recorder, read_run
    from server.config import console_camera, wire_config

    cfg = wire_config(camera=console_camera(near))
    assert (cfg["focus_distance_m"], cfg["focus_band_m"]) == (0.30, 0.004)
    assert cfg["theta_safe_deg"] == pytest.approx(0.8)
    assert wire_config()["theta_safe_deg"] == 0.55 and wire_config()["focus_distance_m"] == 0.405
    rec = Recorder(tmp_path, run_id="r", run_view=RunView(limits=VIEW))
    rec.write("/fov_metrics", 0.0, row(0.0, {"angle_to_axis_deg": 0.7, "angle_to_axis_true_deg": 0.75},
                                       FOV_FIELDS, "/fov_metrics"))
    rec.finish()
    run = read_run(tmp_path / "r.mcap")
    assert json.loads(run.metadata["run"]["view"]) == {"theta_safe_deg": pytest.approx(0.8), "focus_distance_m": 0.30,
                                                        "focus_band_m": 0.004}
    for stored in (True, False):  # the metrics the recorder stored, and those recomputed from the rows
        if not stored:
            run.metadata.pop("metrics")
        m = run.metrics
        assert m["estimated_fov_kept"] == 1.0 and math.isclose(m["max_deviation_deg"], 0.75 - 0.8, abs_tol=1e-12)


def test_the_foxglove_view_draws_the_rigs_camera(tmp_path):
    """A recording whose RunView carries a 640×480 camera, the test rig's limits and stage: the calibration
    is that camera's, the θ_safe circle has the rig's radius f·tan θ_safe, the FoV cone the rig's angle."""
    from controller.foxglove.view import RunView, write_tracker, write_view
    from controller.kinematics.camera import Intrinsics
    from controller.runtime.recording import Recorder, read_run

    K = Intrinsics(width=640, height=480, fx=800.0, fy=806.0, cx=322.0, cy=238.0, fov_width=400, fov_height=300)
    rec = Recorder(tmp_path, run_id="v", run_view=RunView(K=K, limits=VIEW, stage=(0.07, 0.12)))
    write_view(rec, 0.0, np.tile([1.0, 0, 0, 0, 0, 0, 0, 0], (20, 1)))
    write_tracker(rec, 0.0, 10.0, 5.0, 0.9, True, 0.0)
    rec.finish()
    msgs = {topic: m for topic, _, m in read_run(tmp_path / "v.mcap").messages}
    cal = msgs["/camera/calibration"]
    assert (cal["width"], cal["height"]) == (640, 480) and cal["K"] == pytest.approx([800, 0, 322, 0, 806, 238, 0, 0, 1])
    assert msgs["/camera/annotations"]["circles"][0]["diameter"] == pytest.approx(2 * 800.0 * math.tan(VIEW.theta_safe))
    ents = {e["id"]: e for e in msgs["/scene"]["entities"]}
    cone = ents["est/fov_cone"]["cylinders"][0]
    assert cone["size"]["x"] / cone["size"]["z"] == pytest.approx(2 * math.tan(VIEW.theta_safe))
    assert cone["size"]["z"] == pytest.approx(0.304)  # to the band's far edge
    assert ents["stage"]["cylinders"][0]["size"]["x"] == pytest.approx(0.14)  # the rig's stage, not the paper's 0.05 m


def test_rendered_frames_are_sharp_at_the_rigs_focus_distance(near):
    """The simulated camera (sim vision child, twin, rendered experiment) is in focus at the rig's 0.30 m, where
    its start pose puts it: with the paper's 0.405 m focus the same frame is 10 cm out of focus."""
    from dataclasses import replace

    import cv2

    from controller.tracker.render import Style, TextureBank, render_scene

    w = SimWorld(0, "typical", rig=near)
    m = evaluate_model(w.platform, w.q0, w.a_true)
    bank, style = TextureBank.get(7919, 4), replace(Style(), noise=0.0, jpeg_quality=None)

    def sharpness(s):
        img = render_scene(m.pose(1), m.pose(0), s, bank, rng=np.random.default_rng(0))[0]
        return float(cv2.Laplacian(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), cv2.CV_64F).var())

    assert sharpness(replace(style, focus_m=0.30)) > 3 * sharpness(style)  # measured 3.9 against 0.94


def test_the_experiment_runs_on_the_rigs_camera(tmp_path):
    """A rig whose camera is 1280×720 with the same angle of view: the experiment's true and controller
    cameras are that one, the oracle's pixels are in it, and the exact model keeps the tip in its real FoV."""
    from controller.experiment.run import experiment_cameras
    from controller.kinematics.camera import DEFAULT_INTRINSICS, Intrinsics
    from controller.rig.camera_info import camera_info_from_intrinsics, write_camera_info

    s = 1280 / 1920
    K = Intrinsics(width=1280, height=720, fx=DEFAULT_INTRINSICS.fx * s, fy=DEFAULT_INTRINSICS.fy * s, cx=640.0,
                   cy=360.0, fov_width=766, fov_height=500)
    write_camera_info(camera_info_from_intrinsics(K, "small"), tmp_path / "small.yaml")
    rig = paper_rig_variant(tmp_path / "small.toml", ('"cameras/paper_camera_info.yaml"', '"small.yaml"'),
                            ("fov_width_px = 1150", "fov_width_px = 766"), ("fov_height_px = 750", "fov_height_px = 500"))
    cfg = ExperimentConfig(controller="adaptive", duration=4.0, seed=0, mismatch="none", rig=str(rig))
    true, ctrl = experiment_cameras(cfg)
    assert (true.width, true.fx, ctrl.fov_width) == (1280, K.fx, 766)
    res = run_experiment(cfg)
    u = np.asarray(res["series"]["u"])
    assert res["duration_ratio"] == 1.0 and np.nanmax(np.abs(u)) < 766 / 2
