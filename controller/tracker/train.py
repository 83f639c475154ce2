r"""Train a tip-heatmap U-Net on synthetic frames (CPU).

Data: ``images`` full-resolution frames rendered by :mod:`controller.tracker.render` (seed ``seed``,
20 % without a visible tip), resized to 576×576 (INTER_AREA) and split 9:1 into train/validation
by index. Each step draws ``batch`` random 224×224 crops from the training images with the
paper's augmentations (rotate ±30°, rescale 0.8–1.25, blur, colour shift, gamma, brightness,
contrast); 70 % of the crops contain the tip, 15 % cut the shaft just short of the apex
(hard negatives), the rest are random.
Loss: spatial-softmax cross-entropy with a null ("no tip") bin (:mod:`.heatmaps`); AdamW +
OneCycle. Validation decodes the full 576×576 validation images and reports errors in
full-resolution pixels. An "epoch" is ``len(train) / batch`` steps.
"""

from __future__ import annotations

import json
import math
import os
import time

import cv2
import numpy as np

from controller.tracker import heatmaps
from controller.tracker.dataset import NET_SIZE, build_set

CROP = 224
MEAN, STD = 127.5, 64.0  # input normalisation: (BGR − MEAN) / STD


def _crop_centre(xy, axis, rng: np.random.Generator, crop: int, p_tip: float, p_shaft: float):
    """Where to take a crop: (src point, its place in the crop, kind) for positive / shaft-end / random crops."""
    has_tip = xy is not None and not np.isnan(xy[0])
    r = rng.random()
    if has_tip and r < p_tip:
        return np.asarray(xy, float), rng.uniform(1, crop - 2, 2), "tip"
    if axis is not None and not np.isnan(axis[0]) and r < p_tip + p_shaft:
        tip, far = np.asarray(axis[:2], float), np.asarray(axis[2:], float)
        e = (far - tip) / max(np.linalg.norm(far - tip), 1e-6)
        far_l = rng.random() < 0.5  # near the apex, or anywhere up to the chuck (its corners look tip-like)
        for _ in range(20):  # a crop through the shaft, its border cutting it 2–60 px from the apex
            q = tip + e * (rng.uniform(60, 800) if far_l else rng.uniform(2, 60))
            c = q + rng.uniform(-crop / 2, crop / 2, 2) * 0.9
            lo = c - crop / 2
            if not np.all((tip >= lo - 1) & (tip <= lo + crop)):
                return c, np.array([crop / 2, crop / 2]), "shaft"
    return rng.uniform(0, NET_SIZE, 2), np.array([crop / 2, crop / 2]), "random"


def augment_crop(img: np.ndarray, xy, rng: np.random.Generator, crop: int = CROP, p_tip: float = 0.7,
                 axis=None, p_shaft: float = 0.15):
    """One augmented crop (crop×crop×3 uint8) and the tip in crop pixels (or None).

    70 % of the crops contain the tip (if the image has one), 15 % are hard negatives along the
    shaft with the apex outside the crop (half cut 2–60 px short of the apex — the "tip just
    outside the image" case —, half further up, up to the chuck), the rest random.
    """
    ang = math.radians(rng.uniform(-30, 30)) if rng.random() < 0.7 else 0.0
    sc = math.exp(rng.uniform(math.log(0.8), math.log(1.25))) if rng.random() < 0.7 else 1.0
    ca, sa = sc * math.cos(ang), sc * math.sin(ang)
    A = np.array([[ca, -sa], [sa, ca]])
    has_tip = xy is not None and not np.isnan(xy[0])
    src, dst, _ = _crop_centre(xy, axis, rng, crop, p_tip, p_shaft)
    t = dst - A @ src
    M = np.hstack([A, t[:, None]])
    # outside the image: grey 128, i.e. ~0 after normalisation, like the convs' zero padding at real borders
    out = cv2.warpAffine(img, M, (crop, crop), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=(128, 128, 128))
    p = None
    if has_tip:
        q = A @ np.asarray(xy, float) + t
        if -0.5 <= q[0] < crop - 0.5 and -0.5 <= q[1] < crop - 0.5:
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
    return out, p


def to_tensor(batch_u8: np.ndarray):
    """(B, H, W, 3) uint8 BGR -> normalised float32 NCHW tensor in channels_last memory."""
    import torch

    x = torch.from_numpy(batch_u8).permute(0, 3, 1, 2).float()
    return ((x - MEAN) / STD).contiguous(memory_format=torch.channels_last)


def spatial_ce(logits, target):
    """Spatial-softmax cross-entropy; logits (B, 1, H, W), target (B, H·W + 1) with a null bin."""
    import torch

    z = logits.flatten(1).float()
    z = torch.cat([z, torch.full_like(z[:, :1], heatmaps.NULL_LOGIT)], 1)
    return -(target * torch.log_softmax(z, 1)).sum(1).mean()


def evaluate_images(model, imgs: np.ndarray, xy: np.ndarray, threshold: float, bf16: bool = False) -> dict:
    """Decode full 576×576 images; errors in full-res px (x scaled by 1920/576, y by 1080/576)."""
    import torch

    model.eval()
    errs, det, fdet, neg = [], 0, 0, 0
    with torch.inference_mode(), torch.autocast("cpu", torch.bfloat16, enabled=bf16):
        for i in range(0, len(imgs), 16):
            out = model(to_tensor(imgs[i:i + 16])).float().numpy()[:, 0]
            for j, z in enumerate(out):
                gx, gy, conf = heatmaps.decode(z)
                px = heatmaps.grid_to_input(gx, model.stride), heatmaps.grid_to_input(gy, model.stride)
                t = xy[i + j]
                if np.isnan(t[0]):
                    neg += 1
                    fdet += conf >= threshold
                else:
                    det += conf >= threshold
                    errs.append(math.hypot((px[0] - t[0]) * 1920 / NET_SIZE, (px[1] - t[1]) * 1080 / NET_SIZE))
    errs = np.asarray(errs)
    return {"median_px": float(np.median(errs)) if len(errs) else None,
            "p95_px": float(np.percentile(errs, 95)) if len(errs) else None,
            "detection_rate": det / max(len(errs), 1), "false_detection_rate": fdet / max(neg, 1),
            "n_pos": int(len(errs)), "n_neg": int(neg)}


def train(out: str, model_name: str = "lite", images: int = 2000, epochs: int = 14, seed: int = 0,
          batch: int = 16, lr: float = 3e-3, bf16: bool | None = None, threads: int = 1,
          threshold: float = 0.5, workers: int = 2, log=print) -> dict:
    """Render data, train, validate, write ``out`` (.pt) and ``out`` with .json (model card)."""
    import torch

    from controller.tracker import models
    from controller.tracker.infer import has_amx

    t_start = time.time()
    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    cv2.setNumThreads(1)
    bf16 = has_amx() if bf16 is None else bf16
    imgs, xy, axis = build_set(images, seed, workers=workers, log=log)
    t_data = time.time() - t_start
    n_val = max(images // 10, 1)
    tr_i, tr_xy, va_i, va_xy = imgs[:-n_val], xy[:-n_val], imgs[-n_val:], xy[-n_val:]
    log(f"rendered {images} frames in {t_data:.0f} s ({len(tr_i)} train / {n_val} val)")
    model = models.build(model_name).to(memory_format=torch.channels_last)
    steps = max(int(epochs * len(tr_i) / batch), 1)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.15)
    rng = np.random.default_rng(seed + 1)
    g = CROP // model.stride
    losses = []
    for step in range(steps):
        idx = rng.integers(0, len(tr_i), batch)
        crops, tgts = [], []
        for k in idx:
            c, p = augment_crop(tr_i[k], tr_xy[k], rng, axis=axis[k])
            crops.append(c)
            pg = None if p is None else (heatmaps.input_to_grid(p[0], model.stride),
                                         heatmaps.input_to_grid(p[1], model.stride))
            tgts.append(heatmaps.gaussian_target(g, g, pg, 1.0))
        model.train()
        with torch.autocast("cpu", torch.bfloat16, enabled=bf16):
            logits = model(to_tensor(np.stack(crops)))
        loss = spatial_ce(logits, torch.from_numpy(np.stack(tgts)))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        losses.append(float(loss.detach()))
        if (step + 1) % 100 == 0 or step == steps - 1:
            log(f"step {step + 1}/{steps} loss {np.mean(losses[-100:]):.3f} ({time.time() - t_start:.0f} s)")
    model.eval()
    val = evaluate_images(model, va_i, va_xy, threshold)
    wall = time.time() - t_start
    log(f"validation: {val}")
    card = {"model": model_name, "params": models.n_params(model), "stride": model.stride,
            "input": [NET_SIZE, NET_SIZE], "crop": CROP, "images_rendered": images, "train_images": len(tr_i),
            "val_images": n_val, "neg_fraction": 0.2, "crops": "70% tip, 15% shaft hard negatives (apex outside), 15% random", "seed": seed, "epochs": epochs, "steps": steps,
            "batch": batch, "max_lr": lr, "train_bf16_autocast": bool(bf16), "threads": threads,
            "threshold": threshold, "render_wall_s": round(t_data, 1), "wall_s": round(wall, 1),
            "final_loss": float(np.mean(losses[-100:])), "validation": val,
            "normalisation": {"mean": MEAN, "std": STD, "order": "BGR"},
            "loss": "spatial-softmax cross-entropy with null bin, Gaussian sigma 1 cell",
            "optimizer": "AdamW(wd=1e-4) + OneCycle(pct_start=0.15)", "torch": torch.__version__}
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    torch.save({"model": model_name, "state_dict": state, "threshold": threshold, "stride": model.stride,
                "mean": MEAN, "std": STD}, out)
    with open(os.path.splitext(out)[0] + ".json", "w") as f:
        json.dump(card, f, indent=2)
    return card
