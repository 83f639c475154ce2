"""The console checks uploads against the rig's [workspace] (the controller's own), serves it in its config and
workspace endpoints, and uploads the rig's circle; without a rig, the paper's."""

from pathlib import Path

import httpx
import numpy as np

from tests.rig_variant import paper_rig_variant
from tests.server.harness import OP1, VIEWER, auth, light_console


def _rig(folder: Path) -> Path:
    """The paper's rig with the tip workspace moved and lowered: centre (0.30, 0), radius 5 cm, z 0.02–0.08 m."""
    return paper_rig_variant(folder / "moved.toml", ("center_xy_m = [0.0, 0.0]", "center_xy_m = [0.30, 0.0]"),
                             ("radius_m = 0.08", "radius_m = 0.05"), ("z_min_m = 0.10", "z_min_m = 0.02"),
                             ("z_max_m = 0.20", "z_max_m = 0.08"), ("circle_z_m = 0.12", "circle_z_m = 0.05"))


def _line(z: float, x: float = 0.30) -> dict:
    return {"t": [0.0, 10.0], "position": [[x, 0.0, z], [x + 0.01, 0.0, z]]}


def test_uploads_are_checked_against_the_rigs_workspace(tmp_path):
    with light_console(rig=_rig(tmp_path)) as c, httpx.Client(base_url=c.url, timeout=20) as h:
        cfg = h.get("/api/v1/config", headers=auth(VIEWER)).json()["workspace"]
        ws = h.get("/api/v1/workspace", headers=auth(VIEWER)).json()
        for w in (cfg, ws):
            assert w["center_xy"] == [0.30, 0.0] and (w["radius_m"], w["z_min_m"], w["z_max_m"]) == (0.05, 0.02, 0.08)
        assert h.post("/api/v1/trajectories", json=_line(0.05), headers=auth(OP1)).status_code == 201  # the rig's
        r = h.post("/api/v1/trajectories", json=_line(0.12), headers=auth(OP1))  # at the paper's circle height
        assert r.status_code == 422 and "outside workspace [0.02, 0.08] m" in r.text, r.text
        r = h.post("/api/v1/trajectories/paper-circle", headers=auth(OP1))
        assert r.status_code == 201, r.text
        p = r.json()["preview"]
        assert r.json()["name"] == "the rig's circle"
        assert np.allclose(p["bbox_min_m"], [0.26, -0.04, 0.05], atol=1e-6) and p["duration_s"] == 30.0
    with light_console() as c, httpx.Client(base_url=c.url, timeout=20) as h:
        assert h.post("/api/v1/trajectories", json=_line(0.05), headers=auth(OP1)).status_code == 422
        assert h.get("/api/v1/workspace", headers=auth(VIEWER)).json()["z_min_m"] == 0.10


def test_a_rig_without_a_workspace_gets_the_papers(tmp_path):
    """The one rule for a rig without [workspace] (Workspace.from_rig, rig_circle): the paper's workspace and
    circle, which the console's work area takes too."""
    from controller.control.trajectory import Workspace, circle, rig_circle
    from server.config import console_work_area

    assert Workspace.from_rig(None) == Workspace()
    paper = circle()
    assert np.array_equal(rig_circle(None).position, paper.position) and rig_circle(None, 10.0).duration == 10.0
    lines = ("[workspace]", "center_xy_m = [0.0, 0.0]", "radius_m = 0.08", "z_min_m = 0.10", "z_max_m = 0.20",
             "circle_z_m = 0.12")
    rig = paper_rig_variant(tmp_path / "no_ws.toml", *((x, "# " + x) for x in lines))  # [workspace] commented out
    wa = console_work_area(rig)
    assert wa.workspace == Workspace() and wa.circle_name == "the paper's circle"
    assert np.array_equal(wa.circle.position, paper.position)
