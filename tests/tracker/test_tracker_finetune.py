"""Label → fine-tune → eval round trip on a small labelled folder the test renders: JPEG frames (full
and half resolution) + a COCO file through controller.tracker.coco, ``fovcam tracker finetune`` for
one epoch, then ``fovcam tracker eval --data`` with the start and the fine-tuned weights."""

import json
import os

import cv2
import numpy as np
import pytest
import torch

from controller.cli import main as fovcam
from controller.kinematics.camera import DEFAULT_INTRINSICS
from controller.sim.camera import scaled_intrinsics
from controller.tracker.coco import Label, from_pixel, load_labels, save_labels, to_pixel
from controller.tracker.dataset import sample_frame
from controller.tracker.finetune import finetune, split
from controller.tracker.infer import DEFAULT_WEIGHTS, PHOTO_WEIGHTS, TipTracker
from controller.tracker.render import ABSENT, VISIBLE, TextureBank

FRAMES = 40
SEED = 4100  # a data seed of its own (texture bank 4100 + 7919), not the shipped weights' 0


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """40 rendered frames, every 4th at 960×540; 2 of 3 with a visible tip, the rest tip-absent
    (shaft just outside, no drill, apex just outside an edge); partial tips are left unlabelled."""
    d = tmp_path_factory.mktemp("frames")
    bank, labels = TextureBank.get(SEED + 7919, 4), {}
    for i in range(FRAMES):
        K = scaled_intrinsics(DEFAULT_INTRINSICS, 0.5) if i % 4 == 3 else DEFAULT_INTRINSICS
        kind = "visible" if i % 3 else ("shaft", "far", "edge")[i // 3 % 3]
        frame, uv, status = sample_frame(np.random.default_rng([SEED, i]), bank, kind, K=K, with_status=True)
        name = f"t{i:06d}.000000.jpg"
        cv2.imwrite(str(d / name), frame, [cv2.IMWRITE_JPEG_QUALITY, 95])
        if status == VISIBLE:
            labels[name] = Label(K.width, K.height, from_pixel(uv[0] + K.cx, uv[1] + K.cy))
        elif status == ABSENT:
            labels[name] = Label(K.width, K.height, None)
    save_labels(d, labels)
    return d


def _eval(folder, tmp_path, weights=None):
    out = tmp_path / f"eval_{'start' if weights is None else 'tuned'}.json"
    argv = ["tracker", "eval", "--data", str(folder), "--json", str(out), "--per-image"]
    assert fovcam(argv + ([] if weights is None else ["--weights", str(weights)])) == 0
    return json.loads(out.read_text())


def test_round_trip(folder, tmp_path, capsys):
    labels = load_labels(folder)
    n_vis = sum(lab.tip is not None for lab in labels.values())
    n_abs = len(labels) - n_vis
    assert n_vis >= 20 and n_abs >= 10
    start = _eval(folder, tmp_path)
    assert (start["n_visible"], start["n_absent"]) == (n_vis, n_abs)
    # the start weights find these procedural tips (full and half resolution): the pixel mapping is right
    assert start["within_20px_rate"] >= 0.85 and start["median_px"] < 6.0 and start["false_detections"] <= 1
    half = [r for r in start["images"] if r["status"] == "visible" and int(os.path.basename(r["image"])[1:7]) % 4 == 3]
    assert half and all(r["col"] < 960 and r["row"] < 540 for r in half)  # half-res images in their own pixels

    out = tmp_path / "lab.pt"
    assert fovcam(["tracker", "finetune", "--data", str(folder), "--out", str(out), "--epochs", "1",
                   "--batch", "8", "--weights", DEFAULT_WEIGHTS]) == 0
    card = json.loads(out.with_suffix(".json").read_text())
    tr, va = split(len(labels))
    assert card["counts"] == {"images": len(labels), "visible": n_vis, "absent": n_abs}
    assert (card["train_images"], card["val_images"]) == (len(tr), len(va)) and card["steps"] == round(len(tr) / 8)
    assert card["val_counts"]["absent"] < 20 and card["threshold_rule"].startswith("kept from the start weights")
    start_thr = torch.load(DEFAULT_WEIGHTS, weights_only=True)["threshold"]
    assert card["threshold"] == start_thr == torch.load(out, weights_only=True)["threshold"]
    trk = TipTracker(str(out))  # loads unchanged, like the shipped weights
    assert trk.threshold == start_thr and trk.predict(cv2.imread(str(next(iter(folder.glob("*.jpg")))))) is not None

    tuned = _eval(folder, tmp_path, out)
    assert (tuned["n_visible"], tuned["n_absent"]) == (n_vis, n_abs)
    assert tuned["within_20px_rate"] >= start["within_20px_rate"] - 0.15  # one epoch at a small lr: no collapse
    assert tuned["median_px"] <= start["median_px"] + 3.0 and tuned["false_detections"] <= start["false_detections"] + 2


def test_refine_on_a_labelled_folder(folder, tmp_path):
    """``fovcam tracker refine --data``: the refiner trained on the lab's own images (full and half size),
    every 5th held out; the weights load with it and ``eval --data`` scores the refined pixels."""
    labels = load_labels(folder)
    out = tmp_path / "ref.pt"
    assert fovcam(["tracker", "refine", "--data", str(folder), "--weights", DEFAULT_WEIGHTS, "--out", str(out),
                   "--epochs", "1", "--batch", "16"]) == 0
    card = json.loads(out.with_suffix(".json").read_text())["refiner"]
    n_vis = sum(lab.tip is not None for lab in labels.values())
    assert (card["data"]["images"], card["data"]["visible"]) == (len(labels), n_vis)
    assert card["data"]["crops"] == 2 * len(labels) and card["init"] == "first network"
    assert card["validation"]["n_visible_frames"] == sum(
        labels[name].tip is not None for i, name in enumerate(sorted(labels)) if i in set(split(len(labels))[1]))
    assert TipTracker(str(out), script=False).refiner is not None and card["max_lr"] == 2e-3
    res = _eval(folder, tmp_path, out)
    assert (res["n_visible"], res["n_absent"]) == (n_vis, len(labels) - n_vis) and res["median_px"] < 20.0
    again = tmp_path / "ref2.pt"  # weights that carry a refiner: it is the start, at the smaller default rate
    assert fovcam(["tracker", "refine", "--data", str(folder), "--weights", str(out), "--out", str(again),
                   "--epochs", "1", "--batch", "16"]) == 0
    card2 = json.loads(again.with_suffix(".json").read_text())["refiner"]
    assert card2["init"] == "refiner" and card2["max_lr"] == 1e-4
    assert set(card2["validation"]["median_px"]) == {"first", "start_refiner", "refined"}


def test_threshold_recalibrated_with_enough_absent_frames(folder, tmp_path):
    card = finetune([folder], str(tmp_path / "r.pt"), epochs=1, batch=8, min_negatives=2, log=lambda *_: None)
    n_neg = card["val_counts"]["absent"]
    assert n_neg >= 2 and card["threshold_rule"].startswith("recalibrated: Platt map refitted")
    assert f"false detections on the {n_neg} validation" in card["threshold_rule"]
    a, b = card["platt"]
    assert a > 0 and torch.load(tmp_path / "r.pt", weights_only=True)["platt"] == [a, b]
    assert card["validation"]["false_detections"] == 0 and 0.1 <= card["threshold"] <= 0.95  # k = 0 allowed
    assert card["threshold"] > card["validation"]["max_absent_confidence"]
    assert torch.load(tmp_path / "r.pt", weights_only=True)["threshold"] == card["threshold"]


def test_finetune_validation_scores_the_refined_pixel(folder, tmp_path):
    """Start weights that carry a refiner (the shipped photo weights): fine-tuning's validation scores the
    pixel ``TipTracker`` gives, the refiner's, as ``eval --data`` does on the same validation images."""
    card = finetune([folder], str(tmp_path / "p.pt"), weights=PHOTO_WEIGHTS, epochs=1, batch=8, log=lambda *_: None)
    assert card["validation_pixel"].startswith("the start weights' refiner")
    ev = _eval(folder, tmp_path, PHOTO_WEIGHTS)["images"]
    va = set(split(len(ev))[1])
    labels = load_labels(folder)
    errs = [np.hypot(*np.subtract((r["col"], r["row"]), to_pixel(*labels[os.path.basename(r["image"])].tip)))
            for i, r in enumerate(ev) if i in va and r["status"] == "visible"]
    assert len(errs) == card["validation_start"]["n_visible"] >= 4
    assert abs(card["validation_start"]["median_px"] - float(np.median(errs))) < 0.1
    plain = finetune([folder], str(tmp_path / "d.pt"), epochs=1, batch=8, log=lambda *_: None)
    assert plain["validation_pixel"] == "the network's" and plain["refiner"] is None


@pytest.mark.parametrize("argv, message", [
    (["--data", "/nonexistent"], "--data /nonexistent: not a folder"),
    (["--epochs", "0"], "--epochs must be >= 1, got 0"),
    (["--minutes", "-1"], "--minutes must be > 0, got -1"),
    (["--weights", "/nonexistent.pt"], "--weights /nonexistent.pt: no such file"),
])
def test_finetune_bad_options(folder, tmp_path, capsys, argv, message):
    out = tmp_path / "x.pt"
    base = ["tracker", "finetune", "--out", str(out)] + ([] if "--data" in argv else ["--data", str(folder)])
    assert fovcam(base + argv) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"fovcam tracker finetune: {message}" and not out.exists()


def test_unlabelled_folder_is_refused(tmp_path, capsys):
    cv2.imwrite(str(tmp_path / "a.jpg"), np.zeros((8, 8, 3), np.uint8))
    assert fovcam(["tracker", "eval", "--data", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("fovcam tracker eval: ") and "labels.coco.json: no labels file" in err
    assert os.listdir(tmp_path) == ["a.jpg"]
