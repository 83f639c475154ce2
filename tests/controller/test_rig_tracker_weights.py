"""The rig file's ``[camera] tracker_weights`` reaches the U-Net in the simulation (``fovcam controller
--sim --rig FILE --camera unet``), as it does in the hardware mode (controller/cli/hardware.py)."""

import shutil
import time
from pathlib import Path

import pytest
import torch

from controller.cli import stack
from controller.sim.world import SimDriver, SimWorld
from controller.tracker.infer import DEFAULT_WEIGHTS

ROOT = Path(__file__).resolve().parents[2]


def _rig(tmp_path: Path, weights: Path) -> Path:
    d = tmp_path / "rigs"
    for sub in ("robots", "cameras"):
        shutil.copytree(ROOT / "rigs" / sub, d / sub)
    text = (ROOT / "rigs" / "paper.toml").read_text()
    old = 'tracker_weights = "../controller/tracker/weights/lite.pt"'
    assert old in text
    (d / "paper.toml").write_text(text.replace(old, f'tracker_weights = "{weights}"'))
    return d / "paper.toml"


def test_sim_sources_pass_the_rigs_weights(tmp_path, monkeypatch):
    weights = tmp_path / "lab.pt"
    shutil.copy(DEFAULT_WEIGHTS, weights)
    seen = {}

    class Vision:
        def __init__(self, *args, **kw):
            seen.update(kw)

        def tracker(self):
            return "tracker"

    monkeypatch.setattr("controller.sim.vision.VisionProcess", Vision)
    w = SimWorld(seed=0, rig=_rig(tmp_path, weights))
    assert stack.sim_sources(w, SimDriver(w, 0.004), "unet")[0] == "tracker"
    assert Path(seen["weights"]) == weights and seen["tracker"] is True
    seen.clear()
    stack.sim_sources(SimWorld(seed=0), SimDriver(w, 0.004), "unet")  # no rig: the shipped weights
    assert seen["weights"] is None


@pytest.mark.slow  # a spawned vision child that loads torch
def test_the_vision_child_runs_the_given_weights(tmp_path):
    from controller.sim.vision import VisionProcess

    ck = torch.load(DEFAULT_WEIGHTS, weights_only=True)
    ck["threshold"] = 1.5  # confidences are <= 1: these weights never report a visible tip
    torch.save(ck, tmp_path / "never.pt")
    w = SimWorld(seed=1)
    drv = SimDriver(w, 0.004, realtime=True)
    vision = VisionProcess(drv, w.platform, w.a_true, tracker=True, weights=tmp_path / "never.pt")
    src = vision.tracker()
    try:
        deadline, tips = time.monotonic() + 90, []
        while time.monotonic() < deadline and len(tips) < 3:
            drv.read()
            tip, t = src.latest()
            if tip is not None and (not tips or t != tips[-1][1]):
                tips.append((tip, t))
            time.sleep(0.01)
        # the same scene is tracked visible with the shipped weights (tests/controller/test_sim_vision.py)
        assert len(tips) >= 3 and not any(tip.visible for tip, _ in tips)
        assert max(tip.confidence for tip, _ in tips) > 0.5  # the tip is there: only the threshold says no
    finally:
        vision.close()
