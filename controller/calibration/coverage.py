"""Where in the image the calibration's corners lie: a grid of corner counts and the spans covered.

Distortion is only constrained where corners were seen; a vision engineer checks that the corners
reached the image's corners and edges, not just its centre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Coverage", "coverage"]


@dataclass(frozen=True)
class Coverage:
    """Corner coverage of the image.

    Attributes:
        counts: corners per grid cell (grid rows, grid cols), top-left cell first.
        x_span, y_span: (min, max) corner column / row as fractions of the image width / height.
    """

    counts: np.ndarray
    x_span: tuple[float, float]
    y_span: tuple[float, float]

    @property
    def covered_cells(self) -> int:
        return int(np.count_nonzero(self.counts))

    @property
    def n_cells(self) -> int:
        return int(self.counts.size)


def coverage(corner_sets, image_size: tuple[int, int], grid: tuple[int, int] = (4, 3)) -> Coverage:
    """Coverage of the corners of all views.

    Args:
        corner_sets: per view, corners (N, 2) [px] (column, row).
        image_size: (width, height) [px].
        grid: (columns, rows) of the grid.
    """
    w, h = image_size
    pts = np.concatenate([np.asarray(c, dtype=np.float64).reshape(-1, 2) for c in corner_sets])
    ci = np.clip((pts[:, 0] / w * grid[0]).astype(int), 0, grid[0] - 1)
    ri = np.clip((pts[:, 1] / h * grid[1]).astype(int), 0, grid[1] - 1)
    counts = np.zeros((grid[1], grid[0]), dtype=np.int64)
    np.add.at(counts, (ri, ci), 1)
    return Coverage(counts, (float(pts[:, 0].min() / w), float(pts[:, 0].max() / w)),
                    (float(pts[:, 1].min() / h), float(pts[:, 1].max() / h)))
