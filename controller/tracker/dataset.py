r"""Pose sampling, frame generation and the training dataset (crops + paper augmentations).

Poses (SI units): the tip sits near the world origin; the camera looks down obliquely
(elevation 40–80° above the specimen plane, any azimuth, random roll about its axis) from
0.395–0.415 m; the drill comes in from above, tilted 10–55° from vertical, and is kept at most
55° out of the image plane so its projection is never end-on. The camera position is solved so
that the tip lands on a chosen pixel: uniform over the image for positives, 20–1500 px outside
it for negatives (the shaft may still cross the image) or with no drill at all.

Training images are produced by the *same* full-resolution renderer as the evaluation
(1920×1080 → INTER_AREA resize to 576×576, exactly what :class:`~controller.tracker.infer.TipTracker`
does); the network is trained on random 224×224 crops of those 576×576 images, which is the same
scale as inference (the network is fully convolutional) at ~⅙ of the compute.
"""

from __future__ import annotations

import numpy as np

from controller import dq
from controller.camera import DEFAULT_INTRINSICS, Intrinsics
from controller.tracker.render import Style, TextureBank, render_scene

NET_SIZE = 576


def _quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion [w, x, y, z] of a proper rotation matrix."""
    m = R
    tr = np.trace(m)
    if tr > 0:
        s = 2 * np.sqrt(tr + 1)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2 * np.sqrt(1 + m[i, i] - m[j, j] - m[k, k])
        q = np.zeros(4)
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q = np.asarray(q, float)
    return q / np.linalg.norm(q)


def _frame_with_z(z: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Rotation matrix whose third column is unit ``z`` and with a random roll about it."""
    a = rng.standard_normal(3)
    x = a - z * (a @ z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def sample_poses(rng: np.random.Generator, kind: str = "visible", K: Intrinsics = DEFAULT_INTRINSICS):
    """Draw ``(x_cam, x_tip)``; ``kind`` is "visible" (tip in the image), "outside" or "far".

    "outside": tip 20–1500 px beyond an image edge (shaft may cross the image); "far": tip
    ≥ 30 mm away (no drill in view).
    """
    tip = rng.uniform(-2e-3, 2e-3, 3)
    el = np.deg2rad(rng.uniform(40, 80))
    az = rng.uniform(0, 2 * np.pi)
    view = -np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])  # camera -> scene
    while True:
        tilt, daz = np.deg2rad(rng.uniform(10, 55)), rng.uniform(0, 2 * np.pi)
        kdir = np.array([np.sin(tilt) * np.cos(daz), np.sin(tilt) * np.sin(daz), -np.cos(tilt)])
        if abs(kdir @ view) < np.sin(np.deg2rad(55)):
            break
    R_tip = _frame_with_z(kdir, rng)
    R_cam = _frame_with_z(-view, rng)  # −k of the camera is the viewing direction
    if kind == "visible":
        u = rng.uniform(-K.width / 2 + 2, K.width / 2 - 2)
        v = rng.uniform(-K.height / 2 + 2, K.height / 2 - 2)
    else:
        off = rng.uniform(20, 1500) if kind == "outside" else rng.uniform(3000, 6000)
        side = rng.integers(4)
        along = rng.uniform(-0.6, 0.6)
        u, v = [(K.width / 2 + off, along * K.height), (-K.width / 2 - off, along * K.height),
                (along * K.width, K.height / 2 + off), (along * K.width, -K.height / 2 - off)][side]
    dist = rng.uniform(0.395, 0.415)
    ray = R_cam @ np.array([u / K.fx, v / K.fy, -1.0])
    ray /= np.linalg.norm(ray)
    c = tip - dist * ray
    x_cam = dq.from_rt(_quat_from_matrix(R_cam), c)
    x_tip = dq.from_rt(_quat_from_matrix(R_tip), tip)
    return x_cam, x_tip


def sample_frame(rng: np.random.Generator, bank: TextureBank, kind: str = "visible",
                 surface_offset: tuple[float, float] = (2e-3, 25e-3), K: Intrinsics = DEFAULT_INTRINSICS,
                 with_axis: bool = False):
    """Render one random full-resolution frame; returns ``(frame_bgr, uv_or_None)``.

    ``with_axis=True`` adds a third item: the centre-adjusted projections [px] of the tip and of the
    point 2 mm up the shaft, shape (2, 2), even when the tip is outside the image (NaN: no drill).
    """
    x_cam, x_tip = sample_poses(rng, kind, K)
    style = Style.random(rng, len(bank.textures))
    surface_z = float(dq.translation(x_tip)[3] - rng.uniform(*surface_offset))
    draw = kind != "far" or rng.random() < 0.5
    frame, uv = render_scene(x_cam, x_tip, style, bank, surface_z=surface_z, K=K, rng=rng, draw_drill=draw)
    if not with_axis:
        return frame, uv
    from controller import camera

    tip = dq.translation(x_tip)[1:]
    kdir = dq.rotation_matrix(dq.rotation(x_tip))[:, 2]
    p0, p1 = camera.project(x_cam, tip, K), camera.project(x_cam, tip - 2e-3 * kdir, K)
    axis = np.array([p0, p1], float) if (draw and p0 is not None and p1 is not None) else np.full((2, 2), np.nan)
    return frame, uv, axis


def kind_for(i: int, neg_fraction: float) -> str:
    """Deterministic positive/negative schedule: every 1/neg_fraction-th frame is a negative."""
    if neg_fraction <= 0:
        return "visible"
    period = max(int(round(1 / neg_fraction)), 2)
    if i % period != period - 1:
        return "visible"
    return "outside" if (i // period) % 3 != 2 else "far"


def uv_to_net(uv, K: Intrinsics = DEFAULT_INTRINSICS, size: int = NET_SIZE) -> tuple[float, float]:
    """Centre-adjusted full-res pixel -> size×size network-input pixel (pixel centres at integers)."""
    col, row = uv[0] + K.cx, uv[1] + K.cy
    return (col + 0.5) * size / K.width - 0.5, (row + 0.5) * size / K.height - 0.5


def to_net(frame: np.ndarray, uv, K: Intrinsics = DEFAULT_INTRINSICS, size: int = NET_SIZE):
    """Resize a full-res frame to size×size (INTER_AREA) and map the tip to that image's pixels.

    ``x_net = (col + 0.5) size / W − 0.5`` (same for rows). Returns (img, xy or None).
    """
    import cv2

    img = cv2.resize(frame, (size, size), interpolation=cv2.INTER_AREA)
    return img, (None if uv is None else uv_to_net(uv, K, size))


def render_net_frames(seed: int, start: int, stop: int, neg_fraction: float = 0.2, n_textures: int = 8):
    """Frames ``start..stop-1`` of data set ``seed`` at 576×576.

    Returns uint8 images (n, 576, 576, 3), visible-tip xy (n, 2) (NaN: none) and the projected
    axis (n, 4): tip and a point 2 mm up the shaft, in network pixels, even off-image (NaN: no drill).

    Frame i uses ``default_rng([seed, i])`` and the texture bank of ``seed``, so any split of the
    index range over worker processes gives identical data.
    """
    bank = TextureBank.get(seed + 7919, n_textures)
    n = stop - start
    imgs = np.empty((n, NET_SIZE, NET_SIZE, 3), np.uint8)
    xy = np.full((n, 2), np.nan, np.float32)
    axis = np.full((n, 4), np.nan, np.float32)
    for k, i in enumerate(range(start, stop)):
        frame, uv, ax = sample_frame(np.random.default_rng([seed, i]), bank, kind_for(i, neg_fraction),
                                     with_axis=True)
        imgs[k], p = to_net(frame, uv)
        if p is not None:
            xy[k] = p
        if not np.isnan(ax[0, 0]):
            axis[k] = [*uv_to_net(ax[0]), *uv_to_net(ax[1])]
    return imgs, xy, axis


def build_set(n: int, seed: int, neg_fraction: float = 0.2, n_textures: int = 8, workers: int = 1, log=None):
    """Render ``n`` frames of data set ``seed`` (see :func:`render_net_frames`), in ``workers`` processes."""
    chunk = 250
    jobs = [(seed, a, min(a + chunk, n), neg_fraction, n_textures) for a in range(0, n, chunk)]
    if workers <= 1:
        parts = [render_net_frames(*j) for j in jobs]
    else:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(workers) as pool:
            parts = []
            for r in pool.imap(_render_job, jobs):
                parts.append(r)
                if log:
                    log(f"rendered {sum(len(p[0]) for p in parts)}/{n}")
    return tuple(np.concatenate([p[j] for p in parts]) for j in range(3))


def _render_job(args):
    import cv2

    cv2.setNumThreads(1)
    return render_net_frames(*args)
