r"""Pose sampling, frame generation and the training dataset (crops + paper augmentations).

Poses (SI units): the tip sits near the world origin; the camera looks down obliquely
(elevation 40–80° above the specimen plane, any azimuth, random roll about its axis) from
0.395–0.415 m; the drill comes in from above, tilted 10–55° from vertical, and is kept at most
55° out of the image plane so its projection is never end-on. The camera position is solved so
that the tip lands on a chosen pixel: uniform over the image for positives; for negatives 20–100 px
outside an edge or corner with the shaft entering the image ("edge"), 80–2500 px outside with the
shaft or chuck crossing it ("shaft"), 20–1500 px outside ("outside") or with no drill in view
("far"); see :func:`kind_for` for the mix.

Training images are produced by the *same* full-resolution renderer as the evaluation
(1920×1080 → INTER_AREA resize to 576×576, exactly what :class:`~controller.tracker.infer.TipTracker`
does); the network is trained on random 224×224 crops of those 576×576 images, which is the same
scale as inference (the network is fully convolutional) at ~⅙ of the compute.
"""

from __future__ import annotations

import numpy as np

from controller.kinematics import camera, dq
from controller.kinematics.axes import drill_axis
from controller.kinematics.camera import DEFAULT_INTRINSICS, Intrinsics
from controller.tracker.render import ABSENT, PARTIAL, TIP_BACK_M, VISIBLE, Style, TextureBank, render_scene

STATUS_CODE = {VISIBLE: 0, PARTIAL: 1, ABSENT: 2}
N_TEXTURES = 32  # specimen textures per data-set seed

NET_SIZE = 576
BACKGROUNDS = ("procedural", "photos", "mixed")
N_PHOTOS = 96  # photo textures per data-set seed (photos.PhotoBank)
PHOTO_SHARE = 0.6  # of the frames of a "mixed" set
RICH_SHARE = 0.75  # of the frames of a "mixed" set: Style.random_rich, the rest Style.random


def make_bank(seed: int, backgrounds: str = "procedural", split: str = "train", n_textures: int = N_TEXTURES):
    """The background bank of data set ``seed``: procedural textures, photos of ``split``, or both."""
    from controller.tracker.photos import MixedBank, PhotoBank

    if backgrounds not in BACKGROUNDS:
        raise ValueError(f"backgrounds: {backgrounds!r} is not one of {', '.join(BACKGROUNDS)}")
    if backgrounds == "photos":
        return PhotoBank.get(split, seed + 7919, N_PHOTOS)
    proc = TextureBank.get(seed + 7919, n_textures)
    return proc if backgrounds == "procedural" else MixedBank(proc, PhotoBank.get(split, seed + 7919, N_PHOTOS))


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


NEG_KINDS = ("edge", "shaft", "outside", "far")
SHAFT_CHECK_M = 0.03  # "shaft in view" = the projected segment apex .. 30 mm up the bit crosses the image


def _segment_hits_image(p0, p1, K: Intrinsics, margin: float = 0.0) -> bool:
    """Whether the segment p0–p1 (centre-adjusted px) crosses the image rectangle (Liang–Barsky)."""
    lo = np.array([-K.width / 2 + margin, -K.height / 2 + margin])
    hi = -lo
    p0, d = np.asarray(p0, float), np.asarray(p1, float) - np.asarray(p0, float)
    t0, t1 = 0.0, 1.0
    for k in range(2):
        if abs(d[k]) < 1e-12:
            if not lo[k] <= p0[k] <= hi[k]:
                return False
            continue
        a, b = (lo[k] - p0[k]) / d[k], (hi[k] - p0[k]) / d[k]
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    return t0 <= t1


def sample_poses(rng: np.random.Generator, kind: str = "visible", K: Intrinsics = DEFAULT_INTRINSICS):
    """Draw ``(x_cam, x_tip)`` for a frame of the given kind.

    * "visible": tip uniform in the image (a tip within ~35 px of the border may come out "partial",
      see :func:`~controller.tracker.render.tip_status`);
    * "outside": tip 20–1500 px beyond an image edge (the shaft may or may not cross the image);
    * "far": tip ≥ 3000 px away (no drill in view);
    * "edge" (hard negative): apex 20–100 px outside an edge or a corner, the shaft entering the image;
    * "shaft" (hard negative): apex 80–2500 px outside, the shaft (or at long range the chuck)
      crossing the image.
    """
    for _ in range(200):
        out = _sample_poses_once(rng, kind, K)
        if kind not in ("edge", "shaft"):
            return out
        x_cam, x_tip = out
        tip = dq.translation(x_tip)[1:]
        kdir = drill_axis(dq.rotation(x_tip))
        p0 = camera.project(x_cam, tip, K)
        p1 = camera.project(x_cam, tip - SHAFT_CHECK_M * kdir, K)
        if p0 is not None and p1 is not None and _segment_hits_image(p0, p1, K, margin=8.0):
            return out
    return out


def _sample_poses_once(rng: np.random.Generator, kind: str, K: Intrinsics):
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
        if kind == "outside":
            off = rng.uniform(20, 1500)
        elif kind == "edge":
            off = rng.uniform(20.5, 100)
        elif kind == "shaft":
            off = float(np.exp(rng.uniform(np.log(80), np.log(2500))))
        else:
            off = rng.uniform(3000, 6000)
        side = rng.integers(4)
        along = rng.uniform(-0.6, 0.6)  # × the full width/height: beyond the corners too
        if kind in ("edge", "shaft") and rng.random() < 0.3:  # near a corner
            along = float(np.sign(rng.uniform(-1, 1)) * rng.uniform(0.42, 0.58))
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
                 with_axis: bool = False, with_status: bool = False, rich: bool = False,
                 photo_share: float = PHOTO_SHARE, info: dict | None = None):
    """Render one random full-resolution frame; returns ``(frame_bgr, uv_or_None[, status][, axis])``.

    ``rich=True`` draws the training set's domain randomisation (:meth:`Style.random_rich`). With a
    :class:`~controller.tracker.photos.MixedBank`, a share ``photo_share`` of the frames has a photo
    background, the rest a procedural texture. ``info`` (a dict) receives the background's
    ``family`` ("procedural" or the photo family) and ``texture`` index.

    ``uv``: apex pixel when it is in the image. ``with_status=True`` adds the ground-truth status
    ("visible" / "partial" / "absent", :func:`~controller.tracker.render.tip_status`).
    ``with_axis=True`` adds the centre-adjusted projections [px] of the apex, of the point 0.2 mm
    and of the point 2 mm up the bit, shape (3, 2), even when the apex is outside the image (NaN:
    no drill drawn).
    """
    x_cam, x_tip = sample_poses(rng, kind, K)
    style = (Style.random_rich if rich else Style.random)(rng, len(bank.textures))
    n_proc = getattr(bank, "n_procedural", None)
    if n_proc is not None:
        photo = rng.random() < photo_share
        style.texture = int(n_proc + rng.integers(len(bank.textures) - n_proc) if photo else rng.integers(n_proc))
    if info is not None:
        fams = getattr(bank, "family", None)
        info.update(texture=style.texture, family=fams[style.texture] if fams else "procedural")
    surface_z = float(dq.translation(x_tip)[3] - rng.uniform(*surface_offset))
    draw = kind != "far" or rng.random() < 0.5
    frame, uv, status = render_scene(x_cam, x_tip, style, bank, surface_z=surface_z, K=K, rng=rng,
                                     draw_drill=draw, return_status=True)
    out = [frame, uv]
    if with_status:
        out.append(status)
    if with_axis:
        tip = dq.translation(x_tip)[1:]
        kdir = drill_axis(dq.rotation(x_tip))
        ps = [camera.project(x_cam, tip - d * kdir, K) for d in (0.0, TIP_BACK_M, 2e-3)]
        axis = (np.array(ps, float) if (draw and all(p is not None for p in ps)) else np.full((3, 2), np.nan))
        out.append(axis)
    return tuple(out)


NEG_MIX = (("edge", 0.35), ("shaft", 0.30), ("outside", 0.15), ("far", 0.20))  # tip-absent frames


def kind_for(i: int, neg_fraction: float) -> str:
    """Deterministic frame-kind schedule (a golden-ratio sequence over the index).

    A fraction ``neg_fraction`` of the frames are tip-absent, mixed as :data:`NEG_MIX`: mostly hard
    negatives (shaft in view, apex just outside an edge or corner; shaft / chuck crossing the image),
    the rest tip 20–1500 px outside or no drill. ``neg_fraction=1`` gives negatives only.
    """
    r = (i * 0.6180339887498949) % 1.0
    if r >= neg_fraction:
        return "visible"
    r = r / neg_fraction
    acc = 0.0
    for kind, w in NEG_MIX:
        acc += w
        if r < acc:
            return kind
    return NEG_MIX[-1][0]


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


def render_net_frames(seed: int, start: int, stop: int, neg_fraction: float = 0.35, n_textures: int = N_TEXTURES,
                      backgrounds: str = "procedural"):
    """Frames ``start..stop-1`` of data set ``seed`` at 576×576.

    Returns uint8 images (n, 576, 576, 3); the apex xy (n, 2) when it is in the image (NaN: not);
    the ground-truth status code (n,) (:data:`STATUS_CODE`: 0 visible, 1 partial, 2 absent); the
    projected axis (n, 6): apex, the point 0.2 mm and the point 2 mm up the bit, in network pixels,
    even off-image (NaN: no drill).

    Frame i uses ``default_rng([seed, i])`` and the texture bank of ``seed``, so any split of the
    index range over worker processes gives identical data. ``backgrounds`` (:func:`make_bank`,
    training split of the photos): "mixed" also draws :data:`RICH_SHARE` of the frames with the
    rich domain randomisation.
    """
    bank = make_bank(seed, backgrounds, "train", n_textures)
    n = stop - start
    imgs = np.empty((n, NET_SIZE, NET_SIZE, 3), np.uint8)
    xy = np.full((n, 2), np.nan, np.float32)
    status = np.full(n, STATUS_CODE[ABSENT], np.int8)
    axis = np.full((n, 6), np.nan, np.float32)
    for k, i in enumerate(range(start, stop)):
        rng = np.random.default_rng([seed, i])
        rich = backgrounds != "procedural" and rng.random() < RICH_SHARE
        frame, uv, st, ax = sample_frame(rng, bank, kind_for(i, neg_fraction), with_status=True, with_axis=True,
                                         rich=rich)
        imgs[k], p = to_net(frame, uv)
        status[k] = STATUS_CODE[st]
        if p is not None:
            xy[k] = p
        if not np.isnan(ax[0, 0]):
            axis[k] = [c for q in ax for c in uv_to_net(q)]
    return imgs, xy, status, axis


def build_set(n: int, seed: int, neg_fraction: float = 0.35, n_textures: int = N_TEXTURES, workers: int = 1,
              log=None, start: int = 0, backgrounds: str = "procedural"):
    """Render frames ``start..start+n-1`` of data set ``seed`` (:func:`render_net_frames`) in ``workers`` processes."""
    chunk = 125
    jobs = [(seed, a, min(a + chunk, start + n), neg_fraction, n_textures, backgrounds)
            for a in range(start, start + n, chunk)]
    if workers <= 1:
        parts = [render_net_frames(*j) for j in jobs]
    else:
        import multiprocessing as mp

        from controller.tracker.parent_watch import exit_with_parent

        with mp.get_context("spawn").Pool(workers, initializer=exit_with_parent) as pool:
            parts = []
            for r in pool.imap(_render_job, jobs):
                parts.append(r)
                if log and len(parts) % 4 == 0:
                    log(f"rendered {sum(len(p[0]) for p in parts)}/{n}")
    return tuple(np.concatenate([p[j] for p in parts]) for j in range(4))


def cached_set(cache_dir: str | None, n: int, seed: int, **kw):
    """:func:`build_set` through an on-disk cache: the four arrays as ``cache_dir/frames-<key>-{0..3}.npy``
    and a ``frames-<key>.done`` marker (key: a hash of every argument that changes the frames),
    written after the first render and memory-mapped on later calls. ``cache_dir=None`` renders
    without caching."""
    import hashlib
    import os

    if cache_dir is None:
        return build_set(n, seed, **kw)
    key = {k: v for k, v in kw.items() if k not in ("workers", "log")}
    name = hashlib.sha1(repr((n, seed, sorted(key.items()))).encode()).hexdigest()[:16]
    path = os.path.join(cache_dir, f"frames-{name}")
    if os.path.exists(path + ".done"):
        return tuple(np.load(f"{path}-{j}.npy", mmap_mode="r") for j in range(4))
    arrays = build_set(n, seed, **kw)
    os.makedirs(cache_dir, exist_ok=True)
    for j, a in enumerate(arrays):
        np.save(f"{path}-{j}.npy", a)
    open(path + ".done", "w").close()
    return arrays


def _render_job(args):
    import cv2

    cv2.setNumThreads(1)
    return render_net_frames(*args)
