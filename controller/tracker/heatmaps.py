r"""Target heatmaps and their decoding (pure numpy, no torch).

Coordinates: pixel centres at integers. A heatmap cell (i, j) of a stride-``s`` network covers
input pixels ``[s j, s j + s − 1]``, so its centre is at input pixel ``x = s (j + ½) − ½``
(:func:`grid_to_input`, inverse :func:`input_to_grid`).

The network's output is a map of logits ``z`` (H × W) trained with a *spatial-softmax
cross-entropy* over the H·W cells plus one fixed "no tip" logit (value :data:`NULL_LOGIT`): the
target is a normalised Gaussian (σ in cells) when the tip is visible and all mass on the null bin
otherwise. Decoding = argmax, then a local soft-argmax (softmax weights) in a (2r+1)² window;
the confidence is the softmax probability mass (null bin included) inside that window.
"""

from __future__ import annotations

import numpy as np

NULL_LOGIT = 0.0


def input_to_grid(x: float, stride: int) -> float:
    """Input pixel coordinate -> heatmap cell coordinate (both with pixel centres at integers)."""
    return (x + 0.5) / stride - 0.5


def grid_to_input(x: float, stride: int) -> float:
    """Heatmap cell coordinate -> input pixel coordinate."""
    return (x + 0.5) * stride - 0.5


def gaussian_target(h: int, w: int, xy: tuple[float, float] | None, sigma: float = 1.0) -> np.ndarray:
    """Target distribution of shape (h·w + 1,), float32, summing to 1; the last entry is the null bin.

    ``xy``: (x, y) tip position in cell coordinates, or None for "no tip" (all mass on the null bin).
    A tip outside the grid also gives the null target.
    """
    out = np.zeros(h * w + 1, np.float32)
    if xy is None or not (-0.5 <= xy[0] < w - 0.5 and -0.5 <= xy[1] < h - 0.5):
        out[-1] = 1.0
        return out
    ys = np.arange(h, dtype=np.float32)[:, None]
    xs = np.arange(w, dtype=np.float32)[None, :]
    g = np.exp(-((xs - xy[0]) ** 2 + (ys - xy[1]) ** 2) / (2 * sigma * sigma))
    out[:-1] = (g / g.sum()).ravel()
    return out


def decode(logits: np.ndarray, radius: int = 3, null_logit: float = NULL_LOGIT) -> tuple[float, float, float]:
    """Decode an (H, W) logit map -> (x, y, confidence); x, y in cell coordinates, confidence in [0, 1].

    Argmax, then the softmax-weighted mean of the cell coordinates in the (2·radius+1)² window
    around it (clipped at the borders). Confidence: probability mass in that window under the
    softmax over all cells and the null bin.
    """
    z = np.asarray(logits, np.float64)
    h, w = z.shape
    iy, ix = np.unravel_index(int(np.argmax(z)), z.shape)
    m = max(float(z[iy, ix]), null_logit)
    total = float(np.exp(z - m).sum() + np.exp(null_logit - m))
    y0, y1 = max(iy - radius, 0), min(iy + radius + 1, h)
    x0, x1 = max(ix - radius, 0), min(ix + radius + 1, w)
    p = np.exp(z[y0:y1, x0:x1] - m)
    s = float(p.sum())
    ys, xs = np.mgrid[y0:y1, x0:x1]
    return float((p * xs).sum() / s), float((p * ys).sum() / s), s / total


def log_gaussian_map(h: int, w: int, xy: tuple[float, float], sigma: float = 1.0, peak: float = 10.0) -> np.ndarray:
    """Logit map whose softmax is a Gaussian at ``xy`` (cells), for tests: ``peak − d²/(2σ²)``."""
    ys = np.arange(h, dtype=np.float64)[:, None]
    xs = np.arange(w, dtype=np.float64)[None, :]
    return peak - ((xs - xy[0]) ** 2 + (ys - xy[1]) ** 2) / (2 * sigma * sigma)
