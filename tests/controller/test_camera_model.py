"""The camera model's vectorised projection against the one-point one."""

import numpy as np


def test_project_points_is_project_row_by_row():
    from controller.kinematics import camera, dq

    rng = np.random.default_rng(4)
    r = rng.normal(size=4)
    x_cam = dq.from_rt(r / np.linalg.norm(r), rng.normal(size=3) * 0.1)
    pts = rng.normal(size=(40, 3)) * 0.5
    uv = camera.project_points(x_cam, pts)
    for p, row in zip(pts, uv, strict=True):
        one = camera.project(x_cam, p)
        if one is None:
            assert np.all(np.isnan(row))
        else:
            assert np.allclose(row, one, rtol=1e-12, atol=1e-9)
    assert np.isnan(uv).any() and (~np.isnan(uv)).any()  # both cases were tried
