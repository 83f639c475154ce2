"""Photo backgrounds: a split by source group, banks from one split only, rendering over photos."""

import numpy as np
import pytest

from controller.kinematics import camera
from controller.tracker.dataset import make_bank, sample_frame
from controller.tracker.photos import MixedBank, PhotoBank, list_photos, photo_texture, split_photos
from controller.tracker.textures import TextureBank


def test_opencv_doc_photos_are_found_and_split_by_group_not_by_image():
    refs = list_photos("opencv")
    assert len(refs) >= 60  # opencv-doc examples/data (installed by .ci/run)
    splits = {}
    for r in refs:
        splits.setdefault((r.family, r.group), set()).add(r.split)
    assert all(len(s) == 1 for s in splits.values())  # a group never straddles the split
    left = [r for r in refs if r.name.startswith("left") and r.name[4:6].isdigit()]
    assert len(left) >= 13 and len({r.split for r in left}) == 1  # left01..14: one group
    held = split_photos("held_out", "opencv")
    assert 0.1 <= len({r.group for r in held}) / len({r.group for r in refs}) <= 0.35


def test_a_bank_holds_only_its_split_and_is_deterministic():
    held = {f"{r.family}/{r.name}" for r in split_photos("held_out")}
    bank = PhotoBank("train", 3, n=12, size=256)
    assert len(bank.textures) == 12 and not held & set(bank.sources)
    assert bank.periodic == [False] * 12 and all(t.shape == (256, 256, 3) for t in bank.textures)
    again = PhotoBank("train", 3, n=12, size=256)
    assert bank.sources == again.sources and all(np.array_equal(a, b) for a, b in zip(bank.textures, again.textures, strict=True))
    with pytest.raises(ValueError, match="split"):
        split_photos("test")


def test_photo_texture_is_a_square_crop_of_the_image():
    img = np.zeros((300, 500, 3), np.uint8)
    img[:, 250:] = 200
    tex = photo_texture(img, np.random.default_rng(0), size=128)
    assert tex.shape == (128, 128, 3) and tex.dtype == np.uint8
    assert set(np.unique(tex[..., 0])) <= set(range(0, 201))


def test_mixed_bank_renders_photos_and_textures_with_exact_ground_truth():
    bank = MixedBank(TextureBank.get(11, 2, 256), PhotoBank.get("train", 11, 6, 256))  # make_bank's, smaller
    assert set(bank.family) >= {"procedural", "opencv"} and bank.periodic.count(True) == bank.n_procedural == 2
    fams = set()
    for i in range(6):
        info = {}
        rng = np.random.default_rng([11, i])
        frame, uv, status = sample_frame(rng, bank, "visible", with_status=True, rich=True, info=info)
        fams.add(info["family"])
        assert frame.shape == (1080, 1920, 3)
        if status == "visible":
            assert uv is not None and camera.in_image(uv)
    assert "procedural" in fams and len(fams) >= 2
    with pytest.raises(ValueError, match="backgrounds"):
        make_bank(0, "skimage")


def test_closed_loop_through_a_held_out_photo():
    from controller.experiment.run import ExperimentConfig, run_experiment
    from controller.tracker.photos import FAMILIES

    if {r.family for r in list_photos()} != set(FAMILIES):  # the held-out split, hence this scene, needs all three
        pytest.skip("needs opencv-doc, gnome-backgrounds and openarena-081-textures (.ci/run installs them)")

    r = run_experiment(ExperimentConfig(controller="adaptive", duration=1.5, seed=2, tracker="unet",
                                        backgrounds="photos"))
    assert r["backgrounds"] == "photos" and r["tracker"] == "unet"
    assert r["duration_ratio"] == 1.0 and r["collisions"] == 0
    assert r["adaptation_updates"] > 0  # the U-Net's pixels from the photo scene reached the adaptation
    modes = r["pipeline"]["tracker_modes"]  # render "window" (the default): windows, rendered alone, on most frames
    assert r["render"] == "window" and sum(modes.values()) == r["pipeline"]["frames"] - r["pipeline"]["dropped"]
    assert modes["roi"] >= 0.7 * sum(modes.values()), modes


def test_closed_loop_render_full_and_a_bad_render_value():
    from controller.experiment.run import ExperimentConfig, run_experiment

    r = run_experiment(ExperimentConfig(controller="adaptive", duration=1.0, seed=2, tracker="unet", render="full"))
    assert r["render"] == "full" and "tracker_modes" not in r["pipeline"]
    assert r["duration_ratio"] == 1.0 and r["adaptation_updates"] > 0
    with pytest.raises(ValueError, match="render must be one of"):
        ExperimentConfig(tracker="unet", render="half")
