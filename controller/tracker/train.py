r"""Train a tip-heatmap U-Net on synthetic frames (CPU).

Data: ``images`` full-resolution frames rendered by :mod:`controller.tracker.render` (seed ``seed``,
a 32-texture specimen bank; 35 % tip-absent, mostly hard negatives: shaft in view with the apex
just outside an edge or corner, shaft or chuck crossing the image), resized to 576×576
(INTER_AREA) and split 9:1 into train/validation by index; ``val_negatives`` extra tip-absent
frames join the validation split. Ground truth per frame: visible / partial / absent
(:func:`~controller.tracker.render.tip_status`).

Each step draws ``batch`` random 224×224 crops with the paper's augmentations (rotate ±30°,
rescale 0.8–1.25, blur, colour shift, gamma, brightness, contrast): 80 % of the crops of visible
frames contain the tip, 12 % cut the shaft just short of the apex (hard negatives), the rest are
random; crops of tip-absent frames are mostly centred where the shaft enters the image. ``mined``
crops per batch come from tip-absent frames drawn in proportion to their last loss (online
hard-negative mining). A crop's own status (:func:`~controller.tracker.crops.crop_status`) sets its target; partial crops
are left out of the loss.

Loss: spatial-softmax cross-entropy with a null ("no tip") bin (:mod:`.heatmaps`); AdamW +
OneCycle. Validation decodes the full 576×576 validation images as deployed (bf16 on AMX CPUs),
calibrates the confidence threshold (lowest with ≤ 0.5 % false detections on the validation
negatives) and reports errors in full-resolution pixels. An "epoch" is ``len(train) / batch`` steps.
"""

from __future__ import annotations

import json
import os
import time

import cv2
import numpy as np

from controller.tracker import heatmaps
from controller.tracker.confidence import (
    CORRECT_PX,
    apply_platt,
    expected_calibration_error,
    fit_platt,
    is_correct,
)
from controller.tracker.crops import CROP, augment_crop
from controller.tracker.dataset import N_TEXTURES, NEG_MIX, NET_SIZE, cached_set
from controller.tracker.render import ABSENT_MARGIN_PX

MEAN, STD = 127.5, 64.0  # input normalisation: (BGR − MEAN) / STD


def to_tensor(batch_u8: np.ndarray):
    """(B, H, W, 3) uint8 BGR -> normalised float32 NCHW tensor in channels_last memory."""
    import torch

    x = torch.from_numpy(batch_u8).permute(0, 3, 1, 2).float()
    return ((x - MEAN) / STD).contiguous(memory_format=torch.channels_last)


def spatial_ce(logits, target, weight=None, reduce: bool = True):
    """Spatial-softmax cross-entropy; logits (B, 1, H, W), target (B, H·W + 1) with a null bin.

    ``weight`` (B,): per-sample weights (0 = ignored, e.g. a partial tip); the mean is over the
    weighted samples. ``reduce=False`` returns the per-sample losses (B,).
    """
    import torch

    z = logits.flatten(1).float()
    z = torch.cat([z, torch.full_like(z[:, :1], heatmaps.NULL_LOGIT)], 1)
    per = -(target * torch.log_softmax(z, 1)).sum(1)
    if not reduce:
        return per
    if weight is None:
        return per.mean()
    return (per * weight).sum() / weight.sum().clamp_min(1.0)


def confidences(model, imgs: np.ndarray, bf16: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Decode full 576×576 images: predicted (x, y) in 576 px (n, 2) and confidences (n,)."""
    import torch

    model.eval()
    pts, conf = [], []
    with torch.inference_mode(), torch.autocast("cpu", torch.bfloat16, enabled=bf16):
        for i in range(0, len(imgs), 16):
            out = model(to_tensor(imgs[i:i + 16])).float().numpy()[:, 0]
            for z in out:
                gx, gy, c = heatmaps.decode(z)
                pts.append((heatmaps.grid_to_input(gx, model.stride), heatmaps.grid_to_input(gy, model.stride)))
                conf.append(c)
    return np.asarray(pts, float).reshape(-1, 2), np.asarray(conf, float)


def calibrate_threshold(neg_conf: np.ndarray, max_fdr: float = 0.005, floor: float = 0.1,
                        cap: float = 0.95) -> float:
    """Lowest threshold with at most ``max_fdr`` of the negatives' confidences ≥ it (within [floor, cap]).

    With k = ⌊max_fdr · n⌋ allowed false detections, that is just above the (k+1)-th highest
    negative confidence.
    """
    c = np.sort(np.asarray(neg_conf, float))[::-1]
    if len(c) == 0:
        return 0.5
    k = int(np.floor(max_fdr * len(c)))
    thr = float(np.nextafter(c[k], 1.0)) if k < len(c) else 0.0
    return float(min(max(thr, floor), cap))


def errors_px(pts: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Euclidean distances in full-resolution (1920×1080) px of 576-px predictions ``pts`` from ``xy`` (n, 2) each."""
    d = (np.asarray(pts) - np.asarray(xy)) * np.array([1920 / NET_SIZE, 1080 / NET_SIZE])
    return np.hypot(d[:, 0], d[:, 1])


def metrics_at(pts: np.ndarray, conf: np.ndarray, xy: np.ndarray, status: np.ndarray, threshold: float) -> dict:
    """Errors in full-res px over visible frames, detection on visible, false detection on absent."""
    vis, neg = status == 0, status == 2
    errs = errors_px(pts[vis], xy[vis])
    return {"median_px": float(np.median(errs)) if len(errs) else None,
            "p95_px": float(np.percentile(errs, 95)) if len(errs) else None,
            "detection_rate": float((conf[vis] >= threshold).mean()) if vis.any() else None,
            "false_detection_rate": float((conf[neg] >= threshold).mean()) if neg.any() else None,
            "n_visible": int(vis.sum()), "n_absent": int(neg.sum()), "n_partial": int((status == 1).sum())}


def evaluate_images(model, imgs: np.ndarray, xy: np.ndarray, threshold: float, bf16: bool = False,
                    status: np.ndarray | None = None) -> dict:
    """Decode full 576×576 images; errors in full-res px (x scaled by 1920/576, y by 1080/576).

    ``status`` (0 visible, 1 partial, 2 absent; default: visible where ``xy`` is set): partial
    frames are left out of every statistic.
    """
    if status is None:
        status = np.where(np.isnan(xy[:, 0]), 2, 0)
    pts, conf = confidences(model, imgs, bf16)
    return metrics_at(pts, conf, xy, status, threshold)


def draw_batch(n: int, neg_idx: np.ndarray, neg_loss: np.ndarray, batch: int, mined: int,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Frame indices of one batch: ``batch − mined`` uniform over the ``n`` frames, then ``mined`` of the
    tip-absent frames ``neg_idx`` drawn in proportion to their last loss ``neg_loss`` (+ 0.02; online
    hard-negative mining). Returns ``(indices, the drawn positions in neg_idx)``."""
    mi = rng.choice(len(neg_idx), mined, p=(neg_loss + 0.02) / (neg_loss + 0.02).sum()) if mined else np.zeros(0, int)
    return np.concatenate([rng.integers(0, n, batch - mined), neg_idx[mi]]).astype(int), mi


def crop_batch(images, xy, status, idx, rng: np.random.Generator, stride: int, axis=None):
    """Augmented 224×224 crops of the frames ``idx`` (:func:`~controller.tracker.crops.augment_crop`),
    their heatmap targets with the null bin, and their loss weights (0: a partial tip, ignored)."""
    g = CROP // stride
    crops, tgts, wts = [], [], []
    for k in idx:
        c, p, cst = augment_crop(images[k], xy[k], rng, axis=None if axis is None else axis[k], status=int(status[k]))
        crops.append(c)
        pg = None if p is None else (heatmaps.input_to_grid(p[0], stride), heatmaps.input_to_grid(p[1], stride))
        tgts.append(heatmaps.gaussian_target(g, g, pg, 1.0))
        wts.append(0.0 if cst == 1 else 1.0)
    return np.stack(crops), np.stack(tgts), np.asarray(wts, np.float32)


def train_step(model, opt, crops: np.ndarray, tgts: np.ndarray, wts: np.ndarray, bf16: bool) -> tuple[np.ndarray, float]:
    """One optimiser step on a crop batch; returns (per-crop losses, the weighted mean loss)."""
    import torch

    model.train()
    with torch.autocast("cpu", torch.bfloat16, enabled=bf16):
        logits = model(to_tensor(crops))
    per = spatial_ce(logits, torch.from_numpy(tgts), reduce=False)
    w = torch.from_numpy(wts)
    loss = (per * w).sum() / w.sum().clamp_min(1.0)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return per.detach().numpy(), float(loss.detach())


def save_weights(out: str, model, model_name: str, threshold: float, platt, card: dict,
                 mean: float = MEAN, std: float = STD, refiner: dict | None = None) -> None:
    """Write the checkpoint ``out`` (.pt: what :class:`~controller.tracker.infer.TipTracker` loads) and its model
    card (.json beside); ``refiner``: a second-look entry to carry (:mod:`.refine`)."""
    import torch

    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    torch.save({"model": model_name, "state_dict": state, "threshold": float(threshold), "stride": model.stride,
                "mean": mean, "std": std, "platt": None if platt is None else [float(v) for v in platt],
                **({} if refiner is None else {"refiner": refiner})}, out)
    with open(os.path.splitext(out)[0] + ".json", "w") as f:
        json.dump(card, f, indent=2)


def train(out: str, model_name: str = "lite", images: int = 4000, epochs: int = 55, seed: int = 0,
          batch: int = 16, lr: float = 3e-3, bf16: bool | None = None, threads: int = 2,
          threshold: float | None = None, workers: int = 2, neg_fraction: float = 0.35,
          val_negatives: int = 400, mined: int = 3, max_fdr: float = 0.005, backgrounds: str = "procedural",
          init: str | None = None, cache: str | None = None, log=print) -> dict:
    """Render data, train, validate, calibrate the threshold, write ``out`` (.pt) and its .json model card.

    ``images`` frames of data set ``seed`` (``neg_fraction`` tip-absent, mostly hard negatives) are
    split 9:1 by index into train / validation; ``val_negatives`` extra tip-absent frames (indices
    from 1 000 000 on, same seed) join the validation split. ``mined`` crops of each batch come
    from tip-absent training frames drawn in proportion to their last loss (online hard-negative
    mining). ``threshold=None`` calibrates it on the validation split: the lowest giving
    ≤ ``max_fdr`` false detections on the validation negatives (:func:`calibrate_threshold`).
    ``backgrounds``: "procedural", "photos" or "mixed" (:func:`~controller.tracker.dataset.make_bank`;
    photos of the training split only). ``init``: weights to start from (fine-tuning) instead of a
    fresh network. ``cache``: a folder for the rendered frames (:func:`~controller.tracker.dataset.cached_set`),
    so a second run with the same data arguments skips the rendering. The confidence is calibrated on the validation split (:mod:`.confidence`:
    Platt scaling for P(tip within 20 px)) and the threshold is taken on the calibrated scale.
    """
    import torch

    from controller.tracker import models
    from controller.tracker.infer import has_amx

    t_start = time.time()
    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    cv2.setNumThreads(1)
    bf16 = has_amx() if bf16 is None else bf16
    imgs, xy, status, axis = cached_set(cache, images, seed, neg_fraction=neg_fraction, workers=workers, log=log,
                                        backgrounds=backgrounds)
    n_val = max(images // 10, 1)
    tr_i, tr_xy, tr_st, tr_ax = imgs[:-n_val], xy[:-n_val], status[:-n_val], axis[:-n_val]
    va_i, va_xy, va_st = imgs[-n_val:], xy[-n_val:], status[-n_val:]
    if val_negatives > 0:
        ni, nxy, nst, _ = cached_set(cache, val_negatives, seed, neg_fraction=1.0, workers=workers, start=1_000_000,
                                     backgrounds=backgrounds)
        va_i, va_xy, va_st = np.concatenate([va_i, ni]), np.concatenate([va_xy, nxy]), np.concatenate([va_st, nst])
    t_data = time.time() - t_start
    counts = {k: int((tr_st == c).sum()) for k, c in (("visible", 0), ("partial", 1), ("absent", 2))}
    log(f"rendered {images} + {val_negatives} frames in {t_data:.0f} s ({len(tr_i)} train {counts} / "
        f"{len(va_i)} val)")
    if init:
        model, ck = models.load_checkpoint(init)
        if ck["model"] != model_name:
            raise ValueError(f"init: {init} holds a {ck['model']!r} network, not {model_name!r}")
    else:
        model = models.build(model_name)
    model = model.to(memory_format=torch.channels_last)
    steps = max(int(epochs * len(tr_i) / batch), 1)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.15)
    rng = np.random.default_rng(seed + 1)
    neg_idx = np.nonzero(tr_st == 2)[0]
    neg_loss = np.ones(len(neg_idx))  # last loss of each tip-absent frame's crop (mining weights)
    mined = min(mined, batch) if len(neg_idx) else 0
    losses, n_ignored = [], 0
    for step in range(steps):
        idx, mi = draw_batch(len(tr_i), neg_idx, neg_loss, batch, mined, rng)
        crops, tgts, wts = crop_batch(tr_i, tr_xy, tr_st, idx, rng, model.stride, tr_ax)
        n_ignored += int(len(wts) - wts.sum())
        per, loss = train_step(model, opt, crops, tgts, wts, bf16)
        sched.step()
        if mined:
            neg_loss[mi] = per[batch - mined:]
        losses.append(loss)
        if (step + 1) % 100 == 0 or step == steps - 1:
            log(f"step {step + 1}/{steps} loss {np.mean(losses[-100:]):.3f} ({time.time() - t_start:.0f} s)")
    model.eval()
    t_val = time.time()
    pts, raw = confidences(model, va_i, bf16=has_amx())  # as deployed (bf16 on AMX CPUs)
    keep = va_st != 1
    correct = is_correct(errors_px(pts, va_xy), va_st == 0)
    platt = fit_platt(raw[keep], correct[keep])
    conf = apply_platt(raw, platt)
    calibrated = calibrate_threshold(conf[va_st == 2], max_fdr)
    thr = calibrated if threshold is None else float(threshold)
    val = metrics_at(pts, conf, va_xy, va_st, thr)
    val["threshold"] = thr
    val["ece_validation"] = expected_calibration_error(conf[keep], correct[keep])
    val["at_0.5"] = {k: v for k, v in metrics_at(pts, conf, va_xy, va_st, 0.5).items()
                     if k in ("detection_rate", "false_detection_rate")}
    wall = time.time() - t_start
    log(f"validation ({time.time() - t_val:.0f} s): {val}")
    card = {"model": model_name, "params": models.n_params(model), "stride": model.stride,
            "input": [NET_SIZE, NET_SIZE], "crop": CROP, "images_rendered": images + val_negatives,
            "train_images": len(tr_i), "train_counts": counts, "val_images": len(va_i),
            "val_split": f"last {n_val} of {images} frames (9:1 by index) + {val_negatives} tip-absent frames",
            "neg_fraction": neg_fraction, "negative_mix": dict(NEG_MIX), "texture_bank": N_TEXTURES,
            "data_indices": {"train_val": [0, images], "val_negatives": [1_000_000, 1_000_000 + val_negatives]},
            "visibility": "visible: apex and the point 0.2 mm back along the bit in the image; absent: apex > "
                          f"{ABSENT_MARGIN_PX} px outside; partial otherwise (left out of loss and statistics)",
            "crops": "visible frames: 80% tip, 12% shaft hard negatives (apex outside), 8% random; tip-absent frames: 60% at the "
                     f"shaft's entry into the image; {mined}/{batch} per batch mined from tip-absent frames by loss",
            "ignored_crops": n_ignored, "seed": seed, "epochs": epochs, "steps": steps,
            "batch": batch, "max_lr": lr, "train_bf16_autocast": bool(bf16), "threads": threads,
            "threshold": thr, "threshold_rule": (f"lowest with <= {max_fdr:.1%} false detections on the "
                                                 "validation negatives (floor 0.1)" if threshold is None
                                                 else "given"),
            "threshold_calibrated": calibrated, "calibration": {"platt": list(platt), "event": (
                f"tip visible and the pixel within {CORRECT_PX:.0f} px (full resolution)"), "fit_on": "validation split"},
            "backgrounds": backgrounds, "init": os.path.relpath(init) if init else None,
            "render_wall_s": round(t_data, 1), "wall_s": round(wall, 1),
            "final_loss": float(np.mean(losses[-100:])), "validation": val,
            "normalisation": {"mean": MEAN, "std": STD, "order": "BGR"},
            "loss": "spatial-softmax cross-entropy with null bin, Gaussian sigma 1 cell; partial crops ignored",
            "optimizer": "AdamW(wd=1e-4) + OneCycle(pct_start=0.15)", "torch": torch.__version__}
    save_weights(out, model, model_name, thr, platt, card)
    return card
