r"""Rendered board views through a known lens: the calibration's ground truth in simulation.

Pure functions. Each output pixel is ``s × s`` samples; each sample is put back through the lens
(:func:`~controller.kinematics.distortion.distortion_maps`: ``cv2.undistortPoints`` with ``P = K``), its
ray from the pinhole camera ``K`` cut with the board plane, and coloured by the board square it hits
(black, white, a one-square white margin around the board, grey beyond) or, for a printed target
such as a ChArUco board, by the texture's pixel there. The block mean is the pixel.
Board poses are OpenCV's (board frame → camera frame, camera looking along +z): ``x_c = R(rvec) x_b + t``.
"""

from __future__ import annotations

import cv2
import numpy as np

from controller.calibration.board import Chessboard
from controller.kinematics.distortion import distortion_maps

__all__ = ["BLACK", "BACKGROUND", "WHITE", "calibration_poses", "render_board_views", "render_texture_views"]

BLACK, WHITE, BACKGROUND = 30.0, 225.0, 110.0  # grey levels


def _shade(board: Chessboard, xb: np.ndarray, yb: np.ndarray, hit: np.ndarray) -> np.ndarray:
    s = board.square_m
    i, j = np.floor(xb / s), np.floor(yb / s)  # square (i, j) spans corners i..i+1, j..j+1; -1..cols
    on_board = (i >= -1) & (i <= board.cols - 1) & (j >= -1) & (j <= board.rows - 1)
    margin = (xb >= -2 * s) & (xb <= (board.cols + 1) * s) & (yb >= -2 * s) & (yb <= (board.rows + 1) * s)
    out = np.where(margin, WHITE, BACKGROUND)
    out = np.where(on_board & ((i + j) % 2 == 0), BLACK, out)
    return np.where(hit, out, BACKGROUND)


def _board_plane_points(K, D, size: tuple[int, int], poses, s: int):
    """Per pose: the board-plane point ``(x_b, y_b)`` [m] (H·s·W·s,) each lens sample sees, and whether
    its ray hits the plane in front of the camera."""
    mx, my = distortion_maps(K, D, size, s)
    K = np.asarray(K, dtype=np.float64)
    rays = np.stack([(mx - K[0, 2]) / K[0, 0], (my - K[1, 2]) / K[1, 1], np.ones(mx.shape)], axis=-1)
    rays = rays.reshape(-1, 3).astype(np.float32)  # float32 (relative 6e-8): half the time
    for rvec, tvec in poses:
        R = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))[0].astype(np.float32)
        t = np.asarray(tvec, dtype=np.float32).ravel()
        n = R[:, 2]
        denom = rays @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = (n @ t) / denom
        hit = np.isfinite(depth) & (depth > 0)
        pb = (rays * np.where(hit, depth, np.float32(0))[:, None] - t) @ R  # R^T (x_c - t), row-wise
        yield pb[:, 0], pb[:, 1], hit


def _pixels(shade: np.ndarray, size: tuple[int, int], s: int) -> np.ndarray:
    w, h = size
    return np.clip(np.rint(shade.reshape(h, s, w, s).mean(axis=(1, 3))), 0, 255).astype(np.uint8)


def render_board_views(board: Chessboard, K, D, size: tuple[int, int], poses, supersample: int = 2) -> list[np.ndarray]:
    """Grey images (H, W) uint8 of ``board`` at each pose, seen by camera ``K`` (3, 3) [px] through the
    plumb-bob lens ``D`` (``k1, k2, p1, p2, k3``).

    Args:
        board: the target.
        K, D: the true camera.
        size: (width, height) [px].
        poses: ``(rvec (3,) [rad, Rodrigues], tvec (3,) [m])`` pairs, board → camera.
        supersample: samples per pixel and axis.
    """
    s = int(supersample)
    return [_pixels(_shade(board, xb, yb, hit), size, s) for xb, yb, hit in _board_plane_points(K, D, size, poses, s)]


def render_texture_views(texture: np.ndarray, px_per_m: float, origin_px: tuple[float, float], K, D,
                         size: tuple[int, int], poses, supersample: int = 2) -> list[np.ndarray]:
    """Grey images (H, W) uint8 of a printed target, ``texture`` (a grey image, e.g. OpenCV's
    ``CharucoBoard.generateImage``), at each pose through camera ``K`` and lens ``D``.

    The board frame's point ``(x_b, y_b)`` [m] is the texture's pixel centre ``origin_px + px_per_m ·
    (x_b, y_b)`` (column, row), sampled bilinearly; beyond the texture the background grey.
    """
    s = int(supersample)
    tex = np.asarray(texture, dtype=np.float32)
    images = []
    for xb, yb, hit in _board_plane_points(K, D, size, poses, s):
        u = np.where(hit, origin_px[0] + px_per_m * xb, -1e6).astype(np.float32)
        v = np.where(hit, origin_px[1] + px_per_m * yb, -1e6).astype(np.float32)
        shape = (size[1] * s, size[0] * s)
        shade = cv2.remap(tex, u.reshape(shape), v.reshape(shape), cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=BACKGROUND)
        images.append(_pixels(shade, size, s))
    return images


def calibration_poses(board: Chessboard, K, size: tuple[int, int], width_fraction: float = 0.45,
                      tilt_deg: float = 30.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Fifteen board poses a calibration wants: the board centre on a 3×3 grid of the image (at 25, 50
    and 75 % of width and height) and tilted in turn about its x, y and both axes by ±``tilt_deg``, at
    the depth where the untilted board spans ``width_fraction`` of the image width.

    Returns:
        ``(rvec (3,), tvec (3,) [m])`` pairs, board → camera.
    """
    K = np.asarray(K, dtype=np.float64)
    w, h = size
    z = K[0, 0] * (board.cols + 1) * board.square_m / (width_fraction * w)
    centre_b = np.array([(board.cols - 1) / 2, (board.rows - 1) / 2, 0.0]) * board.square_m
    a = np.deg2rad(tilt_deg)
    tilts = [(a, 0), (-a, 0), (0, a), (0, -a), (a / 2, a / 2), (-a / 2, a / 2), (a / 2, -a / 2),
             (-a / 2, -a / 2), (0, 0)]
    spots = [(fu, fv) for fv in (0.25, 0.5, 0.75) for fu in (0.25, 0.5, 0.75)]
    poses = []
    for k in range(15):
        fu, fv = spots[k % 9]
        ax, ay = tilts[(4 * k + k // 9) % 9]
        R = cv2.Rodrigues(np.array([ax, 0.0, 0.0]))[0] @ cv2.Rodrigues(np.array([0.0, ay, 0.0]))[0]
        centre_c = z * np.linalg.solve(K, [fu * w, fv * h, 1.0])
        poses.append((cv2.Rodrigues(R)[0].ravel(), centre_c - R @ centre_b))
    return poses
