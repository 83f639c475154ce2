"""Confidence calibration: Platt fit recovers a known map, ECE and reliability bins by hand."""

import numpy as np
import pytest

from controller.tracker.confidence import (
    apply_platt,
    expected_calibration_error,
    fit_platt,
    plot_reliability,
    reliability_bins,
)


def test_platt_fit_recovers_the_generating_map():
    rng = np.random.default_rng(0)
    raw = rng.uniform(0.01, 0.99, 20000)
    p_true = apply_platt(raw, (2.0, -1.0))
    y = rng.random(len(raw)) < p_true
    a, b = fit_platt(raw, y, l2=0.0)
    assert a == pytest.approx(2.0, abs=0.1) and b == pytest.approx(-1.0, abs=0.1)
    assert expected_calibration_error(apply_platt(raw, (a, b)), y) < 0.02
    assert expected_calibration_error(raw, y) > 0.05  # the raw confidence is not calibrated


def test_platt_is_increasing_and_identity_when_one_class():
    assert fit_platt([0.2, 0.9], [True, True]) == (1.0, 0.0)
    c = apply_platt(np.linspace(0.01, 0.99, 50), (0.7, 0.3))
    assert np.all(np.diff(c) > 0)
    assert np.allclose(apply_platt([0.3], None), [0.3])


def test_ece_and_bins_by_hand(tmp_path):
    conf = np.array([0.05, 0.05, 0.95, 0.95, 0.95, 0.95])
    correct = np.array([0, 0, 1, 1, 1, 0], bool)
    bins = reliability_bins(conf, correct, 10)
    assert bins[0]["n"] == 2 and bins[0]["accuracy"] == 0.0 and bins[9]["n"] == 4 and bins[9]["accuracy"] == 0.75
    assert bins[5]["n"] == 0 and bins[5]["accuracy"] is None
    assert expected_calibration_error(conf, correct) == pytest.approx(2 / 6 * 0.05 + 4 / 6 * 0.2)
    out = tmp_path / "rel.png"
    plot_reliability(bins, str(out), "test")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
