"""Plumb-bob distortion (controller/kinematics/distortion.py) against OpenCV's projectPoints and undistortPoints."""

import cv2
import numpy as np

from controller.kinematics.distortion import distort_image, distort_pixels, distortion_maps, undistort_pixels

K = np.array([[800.0, 0.0, 322.0], [0.0, 806.0, 238.0], [0.0, 0.0, 1.0]])
D = np.array([-0.2, 0.05, 0.001, -0.0005, 0.01])


def test_distort_pixels_is_opencv_project_points():
    rng = np.random.default_rng(3)
    pix = rng.uniform([0, 0], [640, 480], (500, 2))
    norm = np.hstack([(pix - K[:2, 2]) / np.diag(K)[:2], np.ones((500, 1))])
    ref, _ = cv2.projectPoints(norm, np.zeros(3), np.zeros(3), K, D)
    np.testing.assert_allclose(distort_pixels(pix, K, D), ref.reshape(-1, 2), atol=1e-9)


def test_undistort_round_trip_over_the_image():
    cols, rows = np.meshgrid(np.arange(0, 640, 8.0), np.arange(0, 480, 8.0))
    pix = np.stack([cols.ravel(), rows.ravel()], axis=1)
    und = undistort_pixels(pix, K, D)
    assert np.abs(distort_pixels(und, K, D) - pix).max() < 1e-9
    # barrel distortion (k1 < 0) pulls the image corner inward, so the pinhole pixel seen there lies farther out
    assert np.linalg.norm(und[0] - K[:2, 2]) > np.linalg.norm(pix[0] - K[:2, 2]) + 20
    np.testing.assert_array_equal(undistort_pixels(pix, K, np.zeros(5)), pix)


def test_distortion_maps_warp_a_point_to_its_distorted_pixel():
    maps = distortion_maps(K, D, (640, 480))
    img = np.zeros((480, 640), np.float32)
    src = np.array([600.0, 60.0])  # near a corner of the pinhole image
    img[60, 600] = 1.0
    out = distort_image(img, maps)
    peak = np.unravel_index(np.argmax(out), out.shape)
    expected = distort_pixels(src, K, D)[0]
    assert np.hypot(peak[1] - expected[0], peak[0] - expected[1]) <= 1.0
    ident = distortion_maps(K, np.zeros(5), (64, 48))
    np.testing.assert_array_equal(ident[0][5], np.arange(64, dtype=np.float32))
    sx, _ = distortion_maps(K, np.zeros(5), (4, 3), supersample=2)
    np.testing.assert_allclose(sx[0], [-0.25, 0.25, 0.75, 1.25, 1.75, 2.25, 2.75, 3.25])
