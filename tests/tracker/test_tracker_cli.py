import json
import os

import pytest

from controller.cli import tracker as cli
from controller.tracker.infer import DEFAULT_WEIGHTS


def test_train_arguments_parse():
    import argparse

    p = argparse.ArgumentParser()
    cli.add_parser(p.add_subparsers(dest="command"))
    a = p.parse_args(["tracker", "train", "--out", "x.pt", "--model", "resnet18", "--images", "10",
                      "--epochs", "2", "--seed", "3"])
    assert (a.out, a.model, a.images, a.epochs, a.seed) == ("x.pt", "resnet18", 10, 2, 3)
    assert a.func is cli._train


@pytest.mark.skipif(not os.path.exists(DEFAULT_WEIGHTS), reason="no shipped weights")
def test_eval_writes_exactly_the_report_keys(tmp_path):
    out = tmp_path / "e.json"
    assert cli.main(["eval", "--frames", "4", "--negatives", "2", "--seed", "99", "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert list(res)[:7] == ["median_px", "p95_px", "detection_rate", "within_20px_rate", "false_detection_rate",
                             "ms_per_frame", "fps"]  # the report, then the diagnostics
    assert {"by_family", "by_negative_kind", "calibration", "n_visible", "n_without_tip"} <= set(res)
    assert res["n_visible"] == 4 and res["n_without_tip"] == 2 and set(res["by_family"]) == {"procedural"}
    assert res["fps"] > 0 and abs(res["fps"] * res["ms_per_frame"] - 1000) < 1e-6


@pytest.mark.slow
def test_train_end_to_end_small(tmp_path):
    from controller.tracker.train import train

    card = train(str(tmp_path / "t.pt"), images=40, epochs=2, workers=1, val_negatives=8, log=lambda *_: None)
    assert (tmp_path / "t.pt").exists() and (tmp_path / "t.json").exists()
    assert card["steps"] == 4 and card["train_images"] == 36 and card["val_images"] == 12
    assert 0.1 <= card["threshold"] <= 0.95 and card["validation"]["threshold"] == card["threshold"]
    import torch

    assert torch.load(tmp_path / "t.pt", weights_only=True)["threshold"] == card["threshold"]
