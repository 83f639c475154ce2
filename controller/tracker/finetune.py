r"""Fine-tune tracker weights on a lab's own labelled camera images (``fovcam tracker finetune``).

Data: the labelled images of one or more folders (:mod:`.labelled`, labels from :mod:`.coco`),
resized to 576×576 as ``TipTracker`` does. Split *by image*: every 5th labelled image (4, 9, 14, …
in folder then file order) is held out for validation, the rest train.

Training starts from ``weights`` (default the shipped ``weights/lite.pt``) and reuses
:mod:`.train`'s recipe: 224×224 crops with the paper's augmentations (:func:`.crops.augment_crop`:
80 % of a visible-tip image's crops contain the tip, the rest random; crops of tip-absent images
random), Gaussian targets with the null "no tip" bin, spatial-softmax cross-entropy
(:func:`.train.spatial_ce`), ``mined`` crops per batch from tip-absent images drawn by their last
loss, AdamW. The learning rate warms up over the first 5 % and then follows a cosine to 0 over the
run's *progress* = max(step / steps, elapsed / budget), so ``minutes`` ends the run early with the
schedule complete.

Validation scores the pixel the deployed ``TipTracker`` gives: when the start weights carry a refiner
(:mod:`.refine`, carried over unchanged), its second look at each validation image, read from disk at
full resolution.

Confidence and threshold: recalibrated on the validation split (the Platt map of :mod:`.confidence`
refitted, then :func:`.train.calibrate_threshold`, ≤ 0.5 % false detections) when it holds at least
:data:`MIN_CALIBRATION_NEGATIVES` tip-absent images; otherwise the start weights' map and threshold
are kept, and the model card says so. Weights + model card (``.json``
beside) are written the way :func:`.train.train` writes them, so ``TipTracker`` loads them unchanged.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

from controller.tracker.confidence import apply_platt, fit_platt, is_correct
from controller.tracker.crops import CROP
from controller.tracker.dataset import NET_SIZE
from controller.tracker.labelled import LabelledSet, from_net, load_set, score

VAL_EVERY = 5  # every 5th labelled image is held out
MIN_CALIBRATION_NEGATIVES = 20  # tip-absent validation images needed to recalibrate the threshold


def split(n: int, every: int = VAL_EVERY) -> tuple[np.ndarray, np.ndarray]:
    """(train, validation) indices of n images: every ``every``-th (index ≡ every − 1) is validation."""
    idx = np.arange(n)
    val = idx % every == every - 1
    return idx[~val], idx[val]


MIN_IMAGES = 10


def check_counts(data: LabelledSet) -> None:
    """LabelFileError unless there are ≥ :data:`MIN_IMAGES` labelled images and a visible tip to train on."""
    from controller.tracker.coco import LabelFileError

    c = data.counts()
    if c["images"] < MIN_IMAGES:
        raise LabelFileError(f"--data: {c['images']} labelled images, at least {MIN_IMAGES} needed "
                             f"(every {VAL_EVERY}th is held out for validation)")
    if not (data.status[split(len(data.paths))[0]] == 0).any():
        raise LabelFileError("--data: no visible-tip image in the training split: label some tips")


def lr_at(progress: float, max_lr: float, warmup: float = 0.05) -> float:
    """Learning rate at ``progress`` ∈ [0, 1]: linear warm-up, then cosine to 0."""
    if progress < warmup:
        return max_lr * (0.1 + 0.9 * progress / warmup)
    return 0.5 * max_lr * (1.0 + math.cos(math.pi * min((progress - warmup) / (1.0 - warmup), 1.0)))


def refined_pixels(refiner, paths, cols, rows) -> tuple[np.ndarray, np.ndarray]:
    """The refiner's (:class:`~controller.tracker.refine.TipRefiner`) second look at each first-network pixel
    (``cols``, ``rows`` [px of each image]) in the full-resolution images at ``paths``, read from disk."""
    import cv2

    from controller.tracker.refine import frame_reader

    out = []
    for path, c, r in zip(paths, cols, rows, strict=True):
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        out.append(refiner.at(frame_reader(img), img.shape, float(c), float(r)))
    return np.asarray(out, float).reshape(-1, 2).T


def predictions(model, data: LabelledSet, bf16: bool, refiner=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``model`` on the full 576×576 images of ``data``: the pixel ``TipTracker`` would give (each image's
    full-res ``cols``, ``rows`` [px]; the ``refiner``'s second look when there is one) and the raw confidences."""
    from controller.tracker.train import confidences

    pts, raw = confidences(model, data.images, bf16)
    cols, rows = from_net(pts[:, 0], pts[:, 1], data.sizes[:, 0], data.sizes[:, 1])
    if refiner is not None:
        cols, rows = refined_pixels(refiner, data.paths, cols, rows)
    return cols, rows, raw


def validate(model, data: LabelledSet, threshold: float, bf16: bool, platt=None,
             refiner=None) -> tuple[dict, np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """Score ``model`` on ``data`` (:func:`predictions`; confidences through ``platt``, :mod:`.confidence`);
    returns (metrics at ``threshold``, raw confidences, whether each pixel is within 20 px of a visible tip,
    the pixels (cols, rows), for :func:`~controller.tracker.labelled.score` at another threshold)."""
    cols, rows, raw = predictions(model, data, bf16, refiner)
    err = np.hypot(cols - data.tips[:, 0], rows - data.tips[:, 1])
    return (score(data, cols, rows, apply_platt(raw, platt), threshold), raw, is_correct(err, data.status == 0),
            (cols, rows))


def finetune(data_dirs, out: str, weights: str | None = None, epochs: int = 30, minutes: float | None = None,
             batch: int = 16, lr: float = 1e-3, mined: int = 3, seed: int = 0, threads: int = 2,
             bf16: bool | None = None, max_fdr: float = 0.005, min_negatives: int = MIN_CALIBRATION_NEGATIVES,
             log=print) -> dict:
    """Fine-tune ``weights`` on the labelled images of ``data_dirs``; write ``out`` (.pt) and its card.

    ``epochs``: passes of ``len(train) / batch`` steps; ``minutes``: wall-clock budget of the
    training steps (the schedule is compressed to fit, see the module doc); ``min_negatives``: tip-absent
    validation images needed to recalibrate the threshold. Returns the model card.
    """
    import torch

    from controller.tracker import models
    from controller.tracker.infer import DEFAULT_WEIGHTS, has_amx, load_refiner
    from controller.tracker.train import (
        MEAN,
        STD,
        calibrate_threshold,
        crop_batch,
        draw_batch,
        save_weights,
        train_step,
    )

    t_start = time.time()
    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    bf16 = has_amx() if bf16 is None else bf16
    start = weights or DEFAULT_WEIGHTS
    model, ck = models.load_checkpoint(start)
    model = model.to(memory_format=torch.channels_last)
    data = load_set(data_dirs)
    check_counts(data)
    tr_i, va_i = split(len(data.paths))
    tr, va = data.subset(tr_i), data.subset(va_i)
    log(f"{data.counts()} labelled images: train {tr.counts()}, validation {va.counts()}")
    platt0 = ck.get("platt")
    refiner = (None if ck.get("refiner") is None  # carried over unchanged: validation scores its pixel
               else load_refiner(ck["refiner"], float(ck["mean"]), float(ck["std"]), has_amx()))
    start_val = validate(model, va, float(ck["threshold"]), has_amx(), platt0, refiner)[0]
    steps = max(int(round(epochs * len(tr.paths) / batch)), 1)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    rng = np.random.default_rng(seed + 1)
    neg_idx = np.nonzero(tr.status == 2)[0]
    neg_loss = np.ones(len(neg_idx))
    mined = min(mined, batch - 1) if len(neg_idx) else 0
    losses, t_train, step, progress = [], time.time(), 0, 0.0
    budget_s = None if minutes is None else 60.0 * minutes
    while progress < 1.0:
        for group in opt.param_groups:
            group["lr"] = lr_at(progress, lr)
        idx, mi = draw_batch(len(tr.paths), neg_idx, neg_loss, batch, mined, rng)
        crops, tgts, w = crop_batch(tr.images, tr.xy, tr.status, idx, rng, model.stride)
        per, loss = train_step(model, opt, crops, tgts, w, bf16)
        if mined:
            neg_loss[mi] = per[batch - mined:]
        losses.append(loss)
        step += 1
        elapsed = time.time() - t_train
        progress = max(step / steps, elapsed / budget_s if budget_s else 0.0)
        if step % 50 == 0 or progress >= 1.0:
            log(f"step {step}/{steps} loss {np.mean(losses[-50:]):.3f} ({elapsed:.0f} s)")
    model.eval()
    n_neg = int((va.status == 2).sum())
    _, va_raw, va_correct, va_px = validate(model, va, 0.5, has_amx(), refiner=refiner)
    if n_neg >= min_negatives:
        platt = fit_platt(va_raw, va_correct)
        thr = calibrate_threshold(apply_platt(va_raw[va.status == 2], platt), max_fdr)
        rule = (f"recalibrated: Platt map refitted on the {len(va.paths)} validation images, then the lowest threshold "
                f"with <= {max_fdr:.1%} false detections on the {n_neg} validation tip-absent images (floor 0.1)")
    else:
        platt = platt0
        thr = float(ck["threshold"])
        rule = (f"kept from the start weights: only {n_neg} tip-absent validation images "
                f"(< {min_negatives} needed to recalibrate); label more absent frames")
    log(f"threshold {thr:.3f}: {rule}")
    val = score(va, *va_px, apply_platt(va_raw, platt), thr)  # the same pixels at the threshold taken
    wall = time.time() - t_start
    card = {"model": ck["model"], "params": models.n_params(model), "stride": model.stride,
            "input": [NET_SIZE, NET_SIZE], "crop": CROP, "finetuned_from": os.path.abspath(start),
            "data": [os.path.abspath(d) for d in data_dirs], "counts": data.counts(),
            "train_images": len(tr.paths), "train_counts": tr.counts(), "val_images": len(va.paths),
            "val_counts": va.counts(), "val_split": f"every {VAL_EVERY}th labelled image (by image, folder then file order)",
            "crops": f"visible-tip images: 80% tip, 20% random; tip-absent images random; {mined}/{batch} per batch "
                     "mined from tip-absent images by loss",
            "seed": seed, "epochs": epochs, "minutes": minutes, "steps_planned": steps, "steps": step,
            "batch": batch, "max_lr": lr, "schedule": "5% linear warm-up, cosine to 0 over max(step/steps, time/budget)",
            "train_bf16_autocast": bool(bf16), "threads": threads, "threshold": thr, "threshold_rule": rule,
            "threshold_start": float(ck["threshold"]), "platt": platt, "platt_start": platt0, "train_wall_s": round(time.time() - t_train, 1),
            "wall_s": round(wall, 1), "final_loss": float(np.mean(losses[-50:])),
            "validation_start": start_val, "validation": val,
            "normalisation": {"mean": MEAN, "std": STD, "order": "BGR"},
            "loss": "spatial-softmax cross-entropy with null bin, Gaussian sigma 1 cell; partial crops ignored",
            "optimizer": "AdamW(wd=1e-4)", "torch": torch.__version__,
            "refiner": "kept from the start weights, not fine-tuned" if ck.get("refiner") else None,
            "validation_pixel": "the start weights' refiner's (the deployed pixel)" if refiner else "the network's"}
    save_weights(out, model, ck["model"], thr, platt, card, float(ck["mean"]), float(ck["std"]), ck.get("refiner"))
    return card
