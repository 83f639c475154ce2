"""deploy/foxglove/layout.json is the layout :mod:`controller.foxglove.layout` builds, and every topic
and field it names is one a run has."""

import json
from pathlib import Path

import numpy as np

from controller.control.adaptation_gains import parameter_error_by_kind
from controller.foxglove.channels import FOV_FIELDS, TOPICS
from controller.foxglove.layout import PLOTS, layout_json

FILE = Path(__file__).resolve().parents[2] / "deploy" / "foxglove" / "layout.json"


def _panels(node):
    if node.get("type") == "panel":
        yield node
    for item in node.get("items", []):
        yield from _panels(item["content"])


def test_committed_layout_is_the_built_one():
    assert FILE.read_text(encoding="utf-8") == layout_json(), "run: python -m controller.foxglove.layout " + str(FILE)


def test_layout_names_only_recorded_topics_and_fields():
    panels = {p["panelType"]: p for p in _panels(json.loads(FILE.read_text())["content"])}
    assert set(panels) == {"ThreeDee", "Image", "Plot", "Log"}
    assert panels["ThreeDee"]["config"]["followTf"] == "world"
    image = panels["Image"]["config"]["imageMode"]
    named = {image["imageTopic"], image["calibrationTopic"], *image["annotations"], panels["Log"]["config"]["topicToRender"],
             *panels["ThreeDee"]["config"]["topics"]}
    assert named <= set(TOPICS), named - set(TOPICS)
    error_kinds = set(parameter_error_by_kind(np.zeros(88), np.ones(88)))
    plots = [p for p in _panels(json.loads(FILE.read_text())["content"]) if p["panelType"] == "Plot"]
    assert len(plots) == len(PLOTS) == 3
    for p in plots:
        for s in p["config"]["paths"]:
            topic, _, field = s["value"][1:].partition(".")
            assert f"/{topic}" in TOPICS, s["value"]
            assert field in FOV_FIELDS if topic == "fov_metrics" else field.removeprefix("error.") in error_kinds
