import numpy as np

from controller.tracker import heatmaps as H


def test_decode_exact_on_gaussian_heatmaps():
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(500):
        xy = rng.uniform(3.0, 140.0, 2)
        sigma = rng.uniform(0.8, 1.5)
        x, y, conf = H.decode(H.log_gaussian_map(144, 144, xy, sigma))
        worst = max(worst, abs(x - xy[0]), abs(y - xy[1]))
        assert conf > 0.95
    assert worst < 0.1


def test_decode_from_normalised_target_and_confidence():
    t = H.gaussian_target(72, 72, (30.3, 12.7), 1.0)
    assert abs(t.sum() - 1) < 1e-5 and t[-1] == 0
    x, y, _ = H.decode(np.log(t[:-1].reshape(72, 72) + 1e-12) + 8.0)
    assert abs(x - 30.3) < 0.1 and abs(y - 12.7) < 0.1
    # a flat map well below the null logit -> low confidence
    assert H.decode(np.full((72, 72), -12.0))[2] < 0.01


def test_null_target_and_grid_mapping():
    assert H.gaussian_target(8, 8, None)[-1] == 1.0
    assert H.gaussian_target(8, 8, (9.0, 2.0))[-1] == 1.0  # outside the grid
    for s in (1, 2, 4):
        for x in (-0.5, 0.0, 13.25, 575.5):
            assert abs(H.grid_to_input(H.input_to_grid(x, s), s) - x) < 1e-12
    assert H.grid_to_input(0.0, 4) == 1.5  # cell 0 covers input pixels 0..3
