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
hard-negative mining). A crop's own status (:func:`crop_status`) sets its target; partial crops
are left out of the loss.

Loss: spatial-softmax cross-entropy with a null ("no tip") bin (:mod:`.heatmaps`); AdamW +
OneCycle. Validation decodes the full 576×576 validation images as deployed (bf16 on AMX CPUs),
calibrates the confidence threshold (lowest with ≤ 0.5 % false detections on the validation
negatives) and reports errors in full-resolution pixels. An "epoch" is ``len(train) / batch`` steps.
"""

from __future__ import annotations

import json
import math
import os
import time

import cv2
import numpy as np

from controller.tracker import heatmaps
from controller.tracker.dataset import N_TEXTURES, NEG_MIX, NET_SIZE, build_set
from controller.tracker.render import ABSENT_MARGIN_PX

CROP = 224
MEAN, STD = 127.5, 64.0  # input normalisation: (BGR − MEAN) / STD


_ONES = np.ones((NET_SIZE, NET_SIZE), np.uint8)
CROP_MARGIN = 6.0  # apex this far [576-px] outside the crop/image -> "absent" crop (≈ ABSENT_MARGIN_PX = 20 full-res px)


def _entry_point(tip: np.ndarray, e: np.ndarray, size: int = NET_SIZE) -> np.ndarray | None:
    """First point of the shaft ray ``tip + s e`` (s ≥ 0) inside the image, or None."""
    s = np.arange(0.0, 3000.0, 2.0)
    pts = tip[None] + s[:, None] * e[None]
    ok = np.all((pts >= 0) & (pts <= size - 1), 1)
    return pts[int(np.argmax(ok))] if ok.any() else None


def _crop_centre(xy, axis, status, rng: np.random.Generator, crop: int, p_tip: float, p_shaft: float):
    """Where to take a crop: (src point, its place in the crop, kind).

    "tip": the apex anywhere in the crop (visible frames); "edge": tip-absent frames whose shaft
    enters the image, a crop around the entry point (the "apex just outside the frame" look, the
    real border inside the crop); "shaft": a crop through the shaft, its border cutting it 2–60 px
    short of the apex or further up to the chuck; "random".
    """
    has_tip = xy is not None and not np.isnan(xy[0]) and status == 0
    has_axis = axis is not None and not np.isnan(axis[0])
    r = rng.random()
    if has_tip and r < p_tip:
        return np.asarray(xy, float), rng.uniform(1, crop - 2, 2), "tip"
    if not has_axis:
        return rng.uniform(0, NET_SIZE, 2), np.array([crop / 2, crop / 2]), "random"
    tip, far = np.asarray(axis[:2], float), np.asarray(axis[4:6], float)
    e = (far - tip) / max(np.linalg.norm(far - tip), 1e-6)
    if status == 2 and (xy is None or np.isnan(xy[0])) and r < 0.6:
        q = _entry_point(tip, e)
        if q is not None:
            return q, rng.uniform(0.1 * crop, 0.9 * crop, 2), "edge"
    if r < p_tip + p_shaft or (status != 0 and r < 0.85):
        far_l = rng.random() < 0.5  # near the apex, or anywhere up to the chuck (its corners look tip-like)
        for _ in range(20):
            q = tip + e * (rng.uniform(60, 800) if far_l else rng.uniform(2, 60))
            c = q + rng.uniform(-crop / 2, crop / 2, 2) * 0.9
            lo = c - crop / 2
            if not np.all((tip >= lo - 1) & (tip <= lo + crop)) and np.all((q >= 0) & (q < NET_SIZE)):
                return c, np.array([crop / 2, crop / 2]), "shaft"
    return rng.uniform(0, NET_SIZE, 2), np.array([crop / 2, crop / 2]), "random"


def _outside(p: np.ndarray, lo: float, hi: float) -> float:
    """Distance of point p from the square [lo, hi]² (0 inside)."""
    d = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    return float(np.hypot(*d))


def crop_status(axis, M: np.ndarray, crop: int, margin: float = CROP_MARGIN) -> int:
    """Visible (0) / partial (1) / absent (2) of the tip in a crop ``M`` (576 px -> crop px).

    Same rule as :func:`~controller.tracker.render.tip_status` with "in the image" meaning inside
    both the crop and the 576×576 image: visible when the apex and the point 0.2 mm back are in,
    absent when the apex is more than ``margin`` px out, partial otherwise.
    """
    if axis is None or np.isnan(axis[0]):
        return 2
    apex, back = np.asarray(axis[:2], float), np.asarray(axis[2:4], float)
    ca, cb = M[:, :2] @ apex + M[:, 2], M[:, :2] @ back + M[:, 2]
    lo, hi = -0.5, NET_SIZE - 0.5
    inside = (_outside(ca, -0.5, crop - 0.5) == 0 and _outside(cb, -0.5, crop - 0.5) == 0
              and _outside(apex, lo, hi) == 0 and _outside(back, lo, hi) == 0)
    if inside:
        return 0
    if max(_outside(ca, -0.5, crop - 0.5), _outside(apex, lo, hi)) > margin:
        return 2
    return 1


def augment_crop(img: np.ndarray, xy, rng: np.random.Generator, crop: int = CROP, p_tip: float = 0.8,
                 axis=None, p_shaft: float = 0.12, status: int | None = None):
    """One augmented crop (crop×crop×3 uint8), the tip in crop pixels (or None) and the crop's status.

    Crops (:func:`_crop_centre`): 80 % contain the tip on visible frames, 12 % are hard negatives
    along the shaft with the apex outside the crop, the rest random; on tip-absent frames whose
    shaft enters the image 60 % are centred near the entry point. The status (0 visible, 1 partial,
    2 absent; :func:`crop_status`) decides the target: partial crops are left out of the loss.
    """
    if status is None:
        status = 0 if (xy is not None and not np.isnan(xy[0])) else 2
    ang = math.radians(rng.uniform(-30, 30)) if rng.random() < 0.7 else 0.0
    sc = math.exp(rng.uniform(math.log(0.8), math.log(1.25))) if rng.random() < 0.7 else 1.0
    ca, sa = sc * math.cos(ang), sc * math.sin(ang)
    A = np.array([[ca, -sa], [sa, ca]])
    src, dst, _ = _crop_centre(xy, axis, status, rng, crop, p_tip, p_shaft)
    t = dst - A @ src
    M = np.hstack([A, t[:, None]])
    # outside the image: grey 128, i.e. ~0 after normalisation, like the convs' zero padding at real borders
    out = cv2.warpAffine(img, M, (crop, crop), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=(128, 128, 128))
    if axis is not None and not np.isnan(axis[0]):
        cst = crop_status(axis, M, crop)
    else:  # no drill geometry: the frame status, restricted to the crop
        cst = 2
        if xy is not None and not np.isnan(xy[0]):
            q = A @ np.asarray(xy, float) + t
            cst = 0 if (-0.5 <= q[0] < crop - 0.5 and -0.5 <= q[1] < crop - 0.5) else 2
    p = None
    if cst == 0:
        q = A @ np.asarray(axis[:2] if axis is not None and not np.isnan(axis[0]) else xy, float) + t
        p = (float(q[0]), float(q[1]))
    if rng.random() < 0.3:
        out = cv2.GaussianBlur(out, (0, 0), rng.uniform(0.4, 1.8))
    gamma = rng.uniform(0.7, 1.4)
    contrast, bright = rng.uniform(0.7, 1.3), rng.uniform(-30, 30)
    shift = rng.uniform(-18, 18, 3)
    lut = np.arange(256, dtype=np.float32)
    lut = 255.0 * (lut / 255.0) ** gamma
    luts = [np.clip((lut - 128) * contrast + 128 + bright + s, 0, 255).astype(np.uint8) for s in shift]
    out = cv2.merge([cv2.LUT(out[..., c], luts[c]) for c in range(3)])
    valid = cv2.warpAffine(_ONES, M, (crop, crop), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                           borderValue=0)
    if not valid.all():  # beyond the real image border stays grey 128 (≈ the convs' zero padding)
        out[valid == 0] = 128
    return out, p, cst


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


def metrics_at(pts: np.ndarray, conf: np.ndarray, xy: np.ndarray, status: np.ndarray, threshold: float) -> dict:
    """Errors in full-res px over visible frames, detection on visible, false detection on absent."""
    vis, neg = status == 0, status == 2
    d = (pts[vis] - xy[vis]) * np.array([1920 / NET_SIZE, 1080 / NET_SIZE])
    errs = np.hypot(d[:, 0], d[:, 1])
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


def train(out: str, model_name: str = "lite", images: int = 4000, epochs: int = 55, seed: int = 0,
          batch: int = 16, lr: float = 3e-3, bf16: bool | None = None, threads: int = 2,
          threshold: float | None = None, workers: int = 2, neg_fraction: float = 0.35,
          val_negatives: int = 400, mined: int = 3, max_fdr: float = 0.005, log=print) -> dict:
    """Render data, train, validate, calibrate the threshold, write ``out`` (.pt) and its .json model card.

    ``images`` frames of data set ``seed`` (``neg_fraction`` tip-absent, mostly hard negatives) are
    split 9:1 by index into train / validation; ``val_negatives`` extra tip-absent frames (indices
    from 1 000 000 on, same seed) join the validation split. ``mined`` crops of each batch come
    from tip-absent training frames drawn in proportion to their last loss (online hard-negative
    mining). ``threshold=None`` calibrates it on the validation split: the lowest giving
    ≤ ``max_fdr`` false detections on the validation negatives (:func:`calibrate_threshold`).
    """
    import torch

    from controller.tracker import models
    from controller.tracker.infer import has_amx

    t_start = time.time()
    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    cv2.setNumThreads(1)
    bf16 = has_amx() if bf16 is None else bf16
    imgs, xy, status, axis = build_set(images, seed, neg_fraction=neg_fraction, workers=workers, log=log)
    n_val = max(images // 10, 1)
    tr_i, tr_xy, tr_st, tr_ax = imgs[:-n_val], xy[:-n_val], status[:-n_val], axis[:-n_val]
    va_i, va_xy, va_st = imgs[-n_val:], xy[-n_val:], status[-n_val:]
    if val_negatives > 0:
        ni, nxy, nst, _ = build_set(val_negatives, seed, neg_fraction=1.0, workers=workers, start=1_000_000)
        va_i, va_xy, va_st = np.concatenate([va_i, ni]), np.concatenate([va_xy, nxy]), np.concatenate([va_st, nst])
    t_data = time.time() - t_start
    counts = {k: int((tr_st == c).sum()) for k, c in (("visible", 0), ("partial", 1), ("absent", 2))}
    log(f"rendered {images} + {val_negatives} frames in {t_data:.0f} s ({len(tr_i)} train {counts} / "
        f"{len(va_i)} val)")
    model = models.build(model_name).to(memory_format=torch.channels_last)
    steps = max(int(epochs * len(tr_i) / batch), 1)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.15)
    rng = np.random.default_rng(seed + 1)
    g = CROP // model.stride
    neg_idx = np.nonzero(tr_st == 2)[0]
    neg_loss = np.ones(len(neg_idx))  # last loss of each tip-absent frame's crop (mining weights)
    mined = min(mined, batch) if len(neg_idx) else 0
    losses, n_ignored = [], 0
    for step in range(steps):
        mi = rng.choice(len(neg_idx), mined, p=(neg_loss + 0.02) / (neg_loss + 0.02).sum()) if mined else []
        idx = np.concatenate([rng.integers(0, len(tr_i), batch - mined), neg_idx[mi]]).astype(int)
        crops, tgts, wts = [], [], []
        for k in idx:
            c, p, cst = augment_crop(tr_i[k], tr_xy[k], rng, axis=tr_ax[k], status=int(tr_st[k]))
            crops.append(c)
            pg = None if p is None else (heatmaps.input_to_grid(p[0], model.stride),
                                         heatmaps.input_to_grid(p[1], model.stride))
            tgts.append(heatmaps.gaussian_target(g, g, pg, 1.0))
            wts.append(0.0 if cst == 1 else 1.0)
        n_ignored += int(len(wts) - sum(wts))
        model.train()
        with torch.autocast("cpu", torch.bfloat16, enabled=bf16):
            logits = model(to_tensor(np.stack(crops)))
        per = spatial_ce(logits, torch.from_numpy(np.stack(tgts)), reduce=False)
        w = torch.tensor(wts)
        loss = (per * w).sum() / w.sum().clamp_min(1.0)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        if mined:
            neg_loss[mi] = per.detach().numpy()[batch - mined:]
        losses.append(float(loss.detach()))
        if (step + 1) % 100 == 0 or step == steps - 1:
            log(f"step {step + 1}/{steps} loss {np.mean(losses[-100:]):.3f} ({time.time() - t_start:.0f} s)")
    model.eval()
    t_val = time.time()
    pts, conf = confidences(model, va_i, bf16=has_amx())  # as deployed (bf16 on AMX CPUs)
    calibrated = calibrate_threshold(conf[va_st == 2], max_fdr)
    thr = calibrated if threshold is None else float(threshold)
    val = metrics_at(pts, conf, va_xy, va_st, thr)
    val["threshold"] = thr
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
            "threshold_calibrated": calibrated,
            "render_wall_s": round(t_data, 1), "wall_s": round(wall, 1),
            "final_loss": float(np.mean(losses[-100:])), "validation": val,
            "normalisation": {"mean": MEAN, "std": STD, "order": "BGR"},
            "loss": "spatial-softmax cross-entropy with null bin, Gaussian sigma 1 cell; partial crops ignored",
            "optimizer": "AdamW(wd=1e-4) + OneCycle(pct_start=0.15)", "torch": torch.__version__}
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    torch.save({"model": model_name, "state_dict": state, "threshold": thr, "stride": model.stride,
                "mean": MEAN, "std": STD}, out)
    with open(os.path.splitext(out)[0] + ".json", "w") as f:
        json.dump(card, f, indent=2)
    return card
