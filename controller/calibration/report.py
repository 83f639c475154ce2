"""The printed report of an intrinsic calibration: views kept and rejected, errors, intrinsics, coverage."""

from __future__ import annotations

from controller.calibration.coverage import Coverage
from controller.calibration.detect import Rejection, View
from controller.calibration.intrinsics import IntrinsicCalibration

__all__ = ["intrinsics_report"]

_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")


def intrinsics_report(n_frames: int, views: list[View], rejected: list[Rejection], cal: IntrinsicCalibration,
                      cov: Coverage) -> list[str]:
    """Lines: frame counts, each view's RMS error [px] and edge width [px], each rejection and its reason,
    the RMS error, the intrinsics with OpenCV's standard deviations, and the coverage grid."""
    w, h = cal.image_size
    lines = [f"frames: {n_frames} read, {len(views)} used, {len(rejected)} rejected; image {w}x{h} px"]
    lines += [f"  {v.name}: RMS {e:.3f} px, " + (f"edge width {v.edge_width_px:.2f} px" if v.ids is None
                                                  else f"{len(v.ids)} ChArUco corners")
              for v, e in zip(views, cal.view_errors_px, strict=True)]
    lines += [f"  rejected {r.name}: {r.reason}" for r in rejected]
    n_corners = sum(len(v.corners) for v in views)
    lines.append(f"RMS reprojection error: {cal.rms_px:.4f} px over {len(views)} views ({n_corners} corners)")
    values = [cal.K[0, 0], cal.K[1, 1], cal.K[0, 2], cal.K[1, 2], *cal.D]
    lines.append("  " + ", ".join(f"{n} {v:.6g} ± {s:.2g}"
                                  for n, v, s in zip(_NAMES[:4], values[:4], cal.std_intrinsics[:4], strict=True))
                 + " [px]")
    lines.append("  plumb_bob " + ", ".join(f"{n} {v:.6g} ± {s:.2g}"
                                            for n, v, s in zip(_NAMES[4:], values[4:], cal.std_intrinsics[4:],
                                                               strict=True)))
    rows, cols = cov.counts.shape
    lines.append(f"coverage: corners in {cov.covered_cells}/{cov.n_cells} cells of a {cols}x{rows} grid; "
                 f"x {100 * cov.x_span[0]:.0f}-{100 * cov.x_span[1]:.0f} % of the width, "
                 f"y {100 * cov.y_span[0]:.0f}-{100 * cov.y_span[1]:.0f} % of the height")
    lines += ["  " + " ".join(f"{c:5d}" for c in row) for row in cov.counts]
    if cov.covered_cells < cov.n_cells:
        lines.append("  (cells with 0 corners: move the board there for the distortion to be constrained)")
    return lines
