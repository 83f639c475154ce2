"""The Foxglove layout that opens a run, recorded or live (``deploy/foxglove/layout.json``), built
with ``foxglove.layouts``: the 3D view (transform tree and scene, following the world frame), the
camera with its overlays and calibration, plots of the angle to the optical axis θ, the focus
distance and the parameter error, and the event log.

``python -m controller.foxglove.layout [FILE]`` writes it (default: stdout);
``tests/controller/test_foxglove_layout.py`` checks the committed file is this one.
"""

from __future__ import annotations

import json
import sys

import foxglove.layouts as fl

from controller.foxglove.frames import WORLD

__all__ = ["layout", "layout_json", "PLOTS"]

#: Plot panel title -> (FoxQL path, legend label) of each series.
PLOTS: dict[str, tuple[tuple[str, str], ...]] = {
    "θ: angle to the optical axis [deg] (θ_safe = 0.55°)": (
        ("/fov_metrics.angle_to_axis_deg", "θ estimated model"),
        ("/fov_metrics.angle_to_axis_true_deg", "θ true (sim)"),
    ),
    "focus distance [m] (0.405 ± 0.005)": (("/fov_metrics.focus_distance_m", "camera → tip"),),
    "parameter error (sim)": tuple((f"/params.error.{k}", k) for k in (
        "camera_translation_mm", "camera_rotation_deg", "drill_translation_mm", "drill_rotation_deg",
        "base_translation_mm", "base_rotation_deg")),
}


def _plot(title: str, series) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(paths=[
        fl.PlotSeries(value=path, label=label, enabled=True, timestamp_method="receiveTime") for path, label in series]))


def layout() -> fl.Layout:
    three_d = fl.ThreeDeePanel(title="3D: both branches, stage, FoV cone, focus band, est. ghost", config=fl.ThreeDeeConfig(
        follow_tf=WORLD, topics={"/scene": fl.BaseRendererSceneUpdateTopicSettings(visible=True)}))
    camera = fl.ImagePanel(title="camera: FoV rectangle, θ_safe circle, tracked / predicted tip", config=fl.ImageConfig(
        image_mode=fl.ImageModeConfig(image_topic="/camera/compressed", calibration_topic="/camera/calibration",
                                      annotations={"/camera/annotations": fl.ImageAnnotationSettings(visible=True)})))
    plots = [fl.SplitItem(content=_plot(title, series)) for title, series in PLOTS.items()]
    logs = fl.LogPanel(title="events", config=fl.LogConfig(topic_to_render="/log"))
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(proportion=3, content=three_d), fl.SplitItem(proportion=1, content=logs)])),
        fl.SplitItem(proportion=2, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(proportion=2, content=camera), *plots])),
    ]))


def layout_json() -> str:
    """The layout as the committed file holds it (indented JSON, trailing newline)."""
    return json.dumps(json.loads(layout().to_json()), indent=2, ensure_ascii=False) + "\n"


if __name__ == "__main__":
    text = layout_json()
    if len(sys.argv) > 1:
        with open(sys.argv[1], "w", encoding="utf-8") as f:
            f.write(text)
    else:
        sys.stdout.write(text)
