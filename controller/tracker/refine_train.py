r"""``fovcam tracker refine``: train the second look (:mod:`.refine`) for a weights file and add it to it.

Data: ``images`` full-resolution frames of data set ``seed`` rendered as the first network's
training frames are (:func:`~controller.tracker.dataset.sample_frame`, ``default_rng([seed, i])``,
the frame kinds of :func:`~controller.tracker.dataset.kind_for`, photos of the **training** split,
:data:`~controller.tracker.dataset.RICH_SHARE` rich randomisation). The first network of
``weights`` runs on each frame as deployed; its peak gives the crop the refiner will see. Per frame
two crops of :data:`~controller.tracker.refine.CROP` px: one at that peak, and one at the true tip
moved by up to ±56 px per axis (visible tips) or at a uniform random point (tip-absent frames).
Partial tips are left out. With labelled folders of a lab's own images instead (``--data``,
:mod:`.labelled`), the same two crops of each image at its own size (at the camera's scale,
:func:`~controller.tracker.refine.camera_crop`), every 5th image held out, training from the refiner
the weights already carry.

Training: a :class:`~controller.tracker.models.LiteUNet` (started from the first network's weights
when it is one), spatial-softmax cross-entropy with the null bin (:func:`.train.spatial_ce`; the
target a Gaussian of σ 1 cell when the tip lies ≥ 3 px inside the crop, else the null bin), the
eight flips and quarter turns and a gain/offset jitter, AdamW + OneCycle. The last 10 % of the
frames are validation: the peak crops' error before and after, in camera (full-resolution) px.
"""

from __future__ import annotations

import json
import os
import time

import numpy as np

from controller.tracker import heatmaps
from controller.tracker.refine import CROP, SCALE_WIDTH, camera_crop, frame_pixel, frame_reader

JITTER_PX = 56.0  # the true-tip crop's offset, uniform per axis [full-res px]
INSIDE_PX = 3.0  # a tip this close to the crop border or closer counts as outside (null target)


def frame_crops(trk, frame: np.ndarray, tip, rng: np.random.Generator, crop: int = CROP) -> list:
    """The two training crops of one frame of any size (module doc) for the first network ``trk`` (its
    refiner off): ``[(img, tip in crop px (NaN: none), is_peak, the first network's error [camera px, NaN])]``;
    ``tip`` is the frame pixel (col, row) of a visible tip, or None. Crop pixels and camera pixels are
    pixels of a :data:`~controller.tracker.refine.SCALE_WIDTH`-wide frame (the crop's scale,
    :func:`~controller.tracker.refine.camera_crop`)."""
    h_f, w_f = frame.shape[:2]
    peak = frame_pixel(trk.predict(frame), frame.shape, trk.K)
    j = JITTER_PX * w_f / SCALE_WIDTH  # the jitter covers the same part of the scene at any frame size
    other = ((tip[0] + rng.uniform(-j, j), tip[1] + rng.uniform(-j, j)) if tip is not None
             else (rng.uniform(0, w_f), rng.uniform(0, h_f)))
    err = np.nan if tip is None else float(np.hypot(peak[0] - tip[0], peak[1] - tip[1])) * SCALE_WIDTH / w_f
    out = []
    for (c, r), is_peak in ((peak, True), (other, False)):
        img, x0, y0, sc = camera_crop(frame_reader(frame), frame.shape, c, r, crop)
        at = (np.nan, np.nan) if tip is None else ((tip[0] - x0 + 0.5) / sc - 0.5, (tip[1] - y0 + 0.5) / sc - 0.5)
        out.append((img, at, is_peak, err))
    return out


def _stack(rows: list, index: list, crop: int):
    return (np.asarray([r[0] for r in rows], np.uint8).reshape(-1, crop, crop, 3),
            np.asarray([r[1] for r in rows], np.float32).reshape(-1, 2), np.asarray([r[2] for r in rows], bool),
            np.asarray([r[3] for r in rows], np.float32), np.asarray(index, np.int64))


def _first_network(weights: str):
    import torch

    from controller.tracker.infer import TipTracker

    torch.set_num_threads(1)
    trk = TipTracker(weights, threads=1)
    trk.refiner = None  # the first network's own peak
    return trk


def peak_crops(weights: str, seed: int, start: int, stop: int, backgrounds: str = "mixed",
               neg_fraction: float = 0.4, crop: int = CROP, n_textures: int | None = None):
    """Crops of rendered frames ``start..stop-1`` (module doc): ``(crops (m, crop, crop, 3) uint8, tips (m, 2)
    [crop px, NaN: no tip], peak (m,) bool: a peak crop, err (m,) the first network's error [camera px, NaN],
    frame (m,) the frame index)``."""
    from controller.tracker.dataset import N_TEXTURES, RICH_SHARE, kind_for, make_bank, sample_frame
    from controller.tracker.render import ABSENT, PARTIAL

    trk = _first_network(weights)
    bank, K = make_bank(seed, backgrounds, "train", n_textures or N_TEXTURES), trk.K
    rows, index = [], []
    for i in range(start, stop):
        rng = np.random.default_rng([seed, i])
        rich = backgrounds != "procedural" and rng.random() < RICH_SHARE
        frame, uv, status = sample_frame(rng, bank, kind_for(i, neg_fraction), with_status=True, rich=rich)
        if status == PARTIAL:
            continue
        tip = None if status == ABSENT else (uv[0] + K.cx, uv[1] + K.cy)
        for r in frame_crops(trk, frame, tip, np.random.default_rng([seed, i, 1]), crop):
            rows.append(r)
            index.append(i)
    return _stack(rows, index, crop)


def labelled_crops(weights: str, data, seed: int = 0, crop: int = CROP):
    """The same crops of a lab's labelled images (:class:`~controller.tracker.labelled.LabelledSet`), each
    read at its own size; ``frame`` is the image's index in ``data``."""
    import cv2

    trk = _first_network(weights)
    rows, index = [], []
    for i, path in enumerate(data.paths):
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        tip = None if data.status[i] != 0 else tuple(data.tips[i])
        for r in frame_crops(trk, img, tip, np.random.default_rng([seed, i, 1]), crop):
            rows.append(r)
            index.append(i)
    return _stack(rows, index, crop)


def _job(args):
    import cv2

    cv2.setNumThreads(1)
    return peak_crops(*args)


def build_crops(weights: str, images: int, seed: int, workers: int = 2, backgrounds: str = "mixed", log=None,
                n_textures: int | None = None):
    """:func:`peak_crops` of frames ``0..images-1`` in ``workers`` processes (``n_textures``: the
    procedural bank's size, default the training sets')."""
    chunk = 250
    jobs = [(weights, seed, a, min(a + chunk, images), backgrounds, 0.4, CROP, n_textures)
            for a in range(0, images, chunk)]
    if workers <= 1:
        parts = [_job(j) for j in jobs]
    else:
        import multiprocessing as mp

        from controller.tracker.parent_watch import exit_with_parent

        with mp.get_context("spawn").Pool(workers, initializer=exit_with_parent) as pool:
            parts = []
            for r in pool.imap(_job, jobs):
                parts.append(r)
                if log:
                    log(f"cropped {min(len(parts) * chunk, images)}/{images} frames")
    return tuple(np.concatenate([p[j] for p in parts]) for j in range(5))


def targets(tips: np.ndarray, crop: int, stride: int) -> np.ndarray:
    """Heatmap targets with the null bin (B, (crop/stride)² + 1) for tips (B, 2) [crop px, NaN: none]."""
    g = crop // stride
    out = []
    for x, y in tips:
        inside = np.isfinite(x) and INSIDE_PX <= min(x, y) and max(x, y) <= crop - 1 - INSIDE_PX
        xy = (heatmaps.input_to_grid(x, stride), heatmaps.input_to_grid(y, stride)) if inside else None
        out.append(heatmaps.gaussian_target(g, g, xy, 1.0))
    return np.stack(out).astype(np.float32)


def dihedral(img: np.ndarray, tip, turns: int, flip: bool):
    """``img`` (n, n, 3) turned ``turns`` quarter turns (np.rot90) then mirrored left-right if ``flip``,
    and the tip (x, y) [px, pixel centres at integers] with it."""
    n = img.shape[1]
    x, y = tip
    for _ in range(turns):
        img, x, y = np.rot90(img), y, n - 1 - x
    if flip:
        img, x = img[:, ::-1], n - 1 - x
    return np.ascontiguousarray(img), (x, y)


def _located(model, crops: np.ndarray, stride: int) -> np.ndarray:
    """The refiner's tip (x, y) [crop px] on each crop (eval mode, batches of 64)."""
    import torch

    from controller.tracker.train import to_tensor

    model.eval()
    out = []
    with torch.inference_mode():
        for a in range(0, len(crops), 64):
            for z in model(to_tensor(np.asarray(crops[a:a + 64]))).float().numpy()[:, 0]:
                gx, gy, _ = heatmaps.decode(z)
                out.append((heatmaps.grid_to_input(gx, stride), heatmaps.grid_to_input(gy, stride)))
    return np.asarray(out, float).reshape(-1, 2)


def _fit(model, crops, tips, tr: np.ndarray, steps: int, lr: float, batch: int, rng, log, t0: float) -> list:
    """``steps`` AdamW + OneCycle steps on batches of the crops ``tr`` (flips, quarter turns, gain and
    offset jitter; spatial-softmax cross-entropy with the null bin); returns the losses."""
    import torch

    from controller.tracker.train import spatial_ce, to_tensor

    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.1)
    losses = []
    for step in range(steps):
        imgs, pts = [], []
        for i in tr[rng.integers(0, len(tr), batch)]:
            img, tip = dihedral(crops[i], tips[i], int(rng.integers(4)), bool(rng.integers(2)))
            imgs.append(np.clip(img * rng.uniform(0.8, 1.2) + rng.uniform(-20, 20), 0, 255).astype(np.uint8))
            pts.append(tip)
        model.train()
        loss = spatial_ce(model(to_tensor(np.stack(imgs))),
                          torch.from_numpy(targets(np.asarray(pts), CROP, model.stride)))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        losses.append(float(loss.detach()))
        if (step + 1) % 100 == 0 or step == steps - 1:
            log(f"step {step + 1}/{steps} loss {np.mean(losses[-100:]):.3f} ({time.time() - t0:.0f} s)")
    return losses


def train_refiner(weights: str, out: str, images: int = 6000, seed: int = 11, epochs: int = 10, lr: float | None = None,
                  batch: int = 48, threads: int = 2, workers: int = 2, backgrounds: str = "mixed", log=print,
                  n_textures: int | None = None, data_dirs=None) -> dict:
    """Render (or, with ``data_dirs``, read a lab's labelled folders), crop, train, validate (module doc);
    write ``out`` (.pt: ``weights`` with the ``refiner`` entry) and its model card (``weights``' card with a
    ``refiner`` section). ``n_textures``: the procedural texture bank's size (default the training sets'
    32; fewer for a quick test). With ``data_dirs`` every 5th labelled image is held out
    (:func:`~controller.tracker.finetune.split`) and training starts from the refiner ``weights`` carry,
    if any. ``lr``: the peak learning rate, default 2e-3 from the first network's weights and 1e-4 from a
    refiner (a few hundred images at 2e-3 made the shipped refiner worse, README)."""
    import torch

    from controller.tracker import models

    t0 = time.time()
    torch.manual_seed(seed)
    ck = torch.load(weights, map_location="cpu", weights_only=True)
    if data_dirs:
        from controller.tracker.finetune import split
        from controller.tracker.labelled import load_set

        data = load_set(data_dirs)
        crops, tips, peak, err, frame = labelled_crops(weights, data, seed)
        val = np.isin(frame, split(len(data.paths))[1])
        source = {"labelled": [os.path.abspath(d) for d in data_dirs], **data.counts(),
                  "validation": "every 5th labelled image (by image)"}
    else:
        crops, tips, peak, err, frame = build_crops(weights, images, seed, workers, backgrounds, log, n_textures)
        val = frame >= int(0.9 * images)
        source = {"seed": seed, "frames": images, "backgrounds": backgrounds, "photo_split": "train",
                  **({} if n_textures is None else {"procedural_textures": n_textures}),
                  "validation": "frames from 90 % of the index range on"}
    t_data = time.time() - t0
    torch.set_num_threads(threads)  # after the crops: the first network ran on 1 thread in this process
    tr = np.flatnonzero(~val)
    model = models.build("lite")
    start = "refiner" if data_dirs and ck.get("refiner") else ("first network" if ck["model"] == "lite" else None)
    if start is not None:
        model.load_state_dict(ck["refiner"]["state_dict"] if start == "refiner" else ck["state_dict"])
    model = model.to(memory_format=torch.channels_last)
    lr = (1e-4 if start == "refiner" else 2e-3) if lr is None else float(lr)
    vi = np.flatnonzero(val & peak & np.isfinite(err))  # visible tips' peak crops
    errors = {"first": err[vi]}
    if start == "refiner":  # the refiner the weights carried, on the same held-out crops
        errors["start_refiner"] = np.hypot(*(_located(model, crops[vi], model.stride) - tips[vi]).T)
    steps = max(int(epochs * len(tr) / batch), 1)
    losses = _fit(model, crops, tips, tr, steps, lr, batch, np.random.default_rng(seed + 1), log, t0)
    errors["refined"] = np.hypot(*(_located(model, crops[vi], model.stride) - tips[vi]).T)
    validation = {"n_visible_frames": int(len(vi)), "units": "camera px",
                  "median_px": {k: float(np.median(e)) if len(vi) else None for k, e in errors.items()},
                  "within_20px_any_confidence": {k: float((e <= 20).mean()) if len(vi) else None
                                                 for k, e in errors.items()}}
    log(f"validation: {validation}")
    entry = {"model": "lite", "crop": CROP, "stride": model.stride,
             "state_dict": {k: v.detach().clone() for k, v in model.eval().state_dict().items()}}
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    torch.save({**ck, "refiner": entry}, out)
    card_in = os.path.splitext(weights)[0] + ".json"
    card = json.load(open(card_in)) if os.path.exists(card_in) else {}
    data_args = (" ".join(f"--data {d}" for d in data_dirs) if data_dirs
                 else f"--images {images} --seed {seed}")
    card["refiner"] = {
        "what": f"LiteUNet on a {CROP}x{CROP} full-resolution crop at the first network's peak; its peak "
                "replaces the pixel, the confidence stays the first network's (controller/tracker/refine.py)",
        "command": f"fovcam tracker refine --weights {os.path.relpath(weights)} --out {os.path.relpath(out)} "
                   f"{data_args} --epochs {epochs} --lr {lr:g}",
        "data": {**source, "crops": int(len(crops))},
        "init": start, "epochs": epochs, "steps": steps, "batch": batch, "max_lr": lr,
        "final_loss": float(np.mean(losses[-100:])), "render_wall_s": round(t_data, 1),
        "wall_s": round(time.time() - t0, 1), "validation": validation}
    with open(os.path.splitext(out)[0] + ".json", "w") as f:
        json.dump(card, f, indent=2)
    return card
