"""The shipped default weights load and track on held-out synthetic frames (fast)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from controller.tracker import load_tracker, render_frame
from controller.tracker.dataset import sample_poses
from controller.tracker.evaluate import evaluate
from controller.tracker.infer import DEFAULT_WEIGHTS

pytestmark = pytest.mark.skipif(not os.path.exists(DEFAULT_WEIGHTS), reason="no shipped weights")


@pytest.fixture(scope="module")
def tracker():
    return load_tracker(threads=1)


def test_package_import_does_not_import_torch():
    code = "import sys, controller.tracker, controller.tracker.render; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_model_card_next_to_weights():
    card = json.load(open(os.path.splitext(DEFAULT_WEIGHTS)[0] + ".json"))
    assert card["model"] == "lite" and card["wall_s"] < 1800
    assert card["validation"]["median_px"] < 10
    assert os.path.getsize(DEFAULT_WEIGHTS) < 5e6


def test_tracker_uses_the_calibrated_threshold_of_the_model_card(tracker):
    card = json.load(open(os.path.splitext(DEFAULT_WEIGHTS)[0] + ".json"))
    assert tracker.threshold == card["threshold"]
    assert card["validation"]["false_detection_rate"] <= 0.01


def test_shipped_weights_relaxed_accuracy_on_50_frames(tracker):
    m, extra = evaluate(frames=40, negatives=10, seed=4242, tracker=tracker)
    assert set(m) == {"median_px", "p95_px", "detection_rate", "within_20px_rate", "false_detection_rate",
                      "ms_per_frame", "fps"}
    assert m["within_20px_rate"] <= m["detection_rate"]
    assert m["median_px"] < 10.0
    assert m["detection_rate"] >= 0.9
    assert m["false_detection_rate"] <= 0.2
    assert extra["n_visible"] == 40 and extra["n_without_tip"] == 10
    assert set(extra["by_negative_kind"]) <= {"edge", "shaft", "outside", "far"} and len(extra["by_negative_kind"]) >= 3
    assert sum(b["n"] for b in extra["calibration"]["bins"]) == 50 and 0 <= extra["calibration"]["ece"] <= 1


def test_photo_evaluation_counts_each_family_and_uses_held_out_photos_only(tracker):
    m, extra = evaluate(frames=12, negatives=8, seed=4343, tracker=tracker, backgrounds="photos", rich=True)
    fam = extra["by_family"]
    assert "procedural" not in fam and set(fam) <= {"opencv", "openarena", "gnome"}
    assert sum(f["n_visible"] for f in fam.values()) == 12 and sum(f["n_absent"] for f in fam.values()) == 8
    assert extra["backgrounds"] == "photos" and extra["rich"] is True


def test_predict_api_units(tracker):
    rng = np.random.default_rng(5)
    hits = 0
    for _ in range(6):
        x_cam, x_tip = sample_poses(rng)
        frame, uv = render_frame(x_cam, x_tip, rng=rng, seed=77)
        r = tracker.predict(frame)
        assert 0.0 <= r.confidence <= 1.0 and isinstance(r.visible, bool)
        hits += np.hypot(r.u - uv[0], r.v - uv[1]) < 15  # centre-adjusted full-res px
    assert hits >= 5


def test_scripted_network_gives_the_eager_numbers():
    import numpy as np

    from controller.tracker.infer import TipTracker

    eager, scripted = TipTracker(script=False), TipTracker(script=True)
    assert scripted.scripted is not None
    x = eager.preprocess(np.random.default_rng(0).integers(0, 255, (1080, 1920, 3), dtype=np.uint8))
    assert np.allclose(eager.heatmap(x), scripted.heatmap(x), atol=1e-3)
