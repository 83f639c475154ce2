r"""A lab's labelled camera images (folders with a :mod:`.coco` labels file): loading them at the
network's scale, and their evaluation through the deployed :class:`~controller.tracker.infer.TipTracker`.

Each labelled image is read in full (any size W × H), resized to 576×576 with INTER_AREA exactly as
``TipTracker.preprocess`` does, and its tip mapped with the README's pixel-centre formulas:
``col = x − ½`` (COCO → pixel), ``x_576 = (col + ½)·576/W − ½`` (and the same in y with H).

Metrics follow :mod:`.evaluate`'s conventions: errors are Euclidean in the labelled image's own pixels over
*all* visible-tip images (whether or not the tracker flagged them visible); detection rate =
flagged visible (confidence ≥ threshold) over visible-tip images; false-detection rate = flagged
visible over tip-absent images; plus ``within_20px_rate`` = flagged visible *and* within 20 px.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from controller.tracker.coco import LabelFileError, load_labels, to_pixel
from controller.tracker.confidence import (
    CORRECT_PX as WITHIN_PX,  # "tip found": flagged visible and this close [px]
)
from controller.tracker.dataset import NET_SIZE


@dataclass
class LabelledSet:
    """Labelled images at network scale: ``paths`` (image files), ``images`` (n, 576, 576, 3) BGR
    uint8, ``xy`` (n, 2) tip in 576 px (NaN when absent), ``status`` (n,) 0 visible / 2 absent,
    ``sizes`` (n, 2) full-res (W, H) [px], ``tips`` (n, 2) full-res (col, row) [px] (NaN when absent)."""

    paths: list[Path]
    images: np.ndarray
    xy: np.ndarray
    status: np.ndarray
    sizes: np.ndarray
    tips: np.ndarray

    def subset(self, idx) -> LabelledSet:
        idx = np.asarray(idx, int)
        return LabelledSet([self.paths[i] for i in idx], self.images[idx], self.xy[idx], self.status[idx],
                           self.sizes[idx], self.tips[idx])

    def counts(self) -> dict:
        return {"images": len(self.paths), "visible": int((self.status == 0).sum()),
                "absent": int((self.status == 2).sum())}


def to_net(col: float, row: float, width: int, height: int, size: int = NET_SIZE) -> tuple[float, float]:
    """Full-res pixel (col, row) of a W × H image -> its pixel in the size×size network input."""
    return (col + 0.5) * size / width - 0.5, (row + 0.5) * size / height - 0.5


def from_net(x: np.ndarray, y: np.ndarray, width, height, size: int = NET_SIZE):
    """Network-input pixels -> full-res (col, row) of W × H images (arrays broadcast)."""
    return (np.asarray(x) + 0.5) * np.asarray(width) / size - 0.5, (np.asarray(y) + 0.5) * np.asarray(height) / size - 0.5


def load_set(folders, size: int = NET_SIZE) -> LabelledSet:
    """Every labelled image of ``folders`` (each with ``labels.coco.json``), in folder then file order.

    :class:`~controller.tracker.coco.LabelFileError` (one line) on a bad labels file, an unreadable
    image or an image whose size is not the one in the labels file.
    """
    paths, imgs, xy, st, sizes, tips = [], [], [], [], [], []
    for folder in folders:
        folder = Path(folder)
        if not folder.is_dir():
            raise LabelFileError(f"--data {folder}: not a folder")
        for name, lab in sorted(load_labels(folder).items()):
            img = cv2.imread(str(folder / name), cv2.IMREAD_COLOR)
            if img is None:
                raise LabelFileError(f"{folder / name}: not a readable image")
            if (img.shape[1], img.shape[0]) != (lab.width, lab.height):
                raise LabelFileError(f"{folder / name}: is {img.shape[1]}×{img.shape[0]} px, the labels file says "
                                     f"width {lab.width}, height {lab.height}")
            paths.append(folder / name)
            imgs.append(cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA))
            sizes.append((lab.width, lab.height))
            if lab.tip is None:
                xy.append((np.nan, np.nan))
                tips.append((np.nan, np.nan))
                st.append(2)
            else:
                col, row = to_pixel(*lab.tip)
                xy.append(to_net(col, row, lab.width, lab.height, size))
                tips.append((col, row))
                st.append(0)
    if not paths:
        raise LabelFileError(f"--data {', '.join(map(str, folders))}: no labelled images")
    return LabelledSet(paths, np.stack(imgs), np.asarray(xy, float), np.asarray(st, int),
                       np.asarray(sizes, int), np.asarray(tips, float))


def metrics(errors_px, visible_flag, pos_conf, neg_flag, threshold: float) -> dict:
    """Report of one labelled set: ``errors_px`` (visible-tip images, full-res px), ``visible_flag``
    their "tracker says visible", ``pos_conf`` their confidences, ``neg_flag`` "says visible" on the
    tip-absent images: :func:`controller.tracker.evaluate.summarise` plus counts and extremes."""
    from controller.tracker.evaluate import summarise

    e = np.asarray(errors_px, float)
    nf = np.asarray(neg_flag, bool)
    have = len(e) > 0
    out = {"within_20px_rate": None, "median_px": None, "p95_px": None, "detection_rate": None,
           "false_detection_rate": None, **summarise(e, visible_flag, nf)}
    out.update(max_px=float(e.max()) if have else None, frac_gt_20px=float(np.mean(e > WITHIN_PX)) if have else None,
               false_detections=int(nf.sum()), min_visible_confidence=float(np.min(pos_conf)) if have else None,
               threshold=float(threshold))
    return out


def score(data: LabelledSet, cols, rows, conf, threshold: float) -> dict:
    """:func:`metrics` of predictions (full-res ``cols``, ``rows`` [px], confidences) on ``data``."""
    conf = np.asarray(conf, float)
    vis, neg = data.status == 0, data.status == 2
    errs = np.hypot(np.asarray(cols)[vis] - data.tips[vis, 0], np.asarray(rows)[vis] - data.tips[vis, 1])
    out = metrics(errs, conf[vis] >= threshold, conf[vis], conf[neg] >= threshold, threshold)
    out["max_absent_confidence"] = float(conf[neg].max()) if neg.any() else None
    return out


def evaluate_folders(folders, weights: str | None = None, threads: int | None = 1, bf16: bool | None = None,
                     per_image: bool = False) -> dict:
    """Run the deployed ``TipTracker.predict`` on every labelled full-resolution image of ``folders``
    (re-read from disk, each with its own W × H, as the vision child gives it frames of another size than
    the camera's) and score it (:func:`score`) in the image's own pixels. ``per_image`` adds each image's
    prediction."""
    from controller.tracker.infer import TipTracker
    from controller.tracker.refine import frame_pixel

    data = load_set(folders)
    trk = TipTracker(weights, threads=threads, bf16=bf16)
    cols, rows, conf = [], [], []
    for path in data.paths:
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        res = trk.predict(img)
        col, row = frame_pixel(res, img.shape, trk.K)  # K px -> this image's px
        cols.append(col)
        rows.append(row)
        conf.append(res.confidence)
    out = {"weights": str(weights) if weights else "shipped lite.pt", "data": [str(f) for f in folders],
           **score(data, cols, rows, conf, trk.threshold)}
    if per_image:
        out["images"] = [{"image": str(n), "status": "visible" if s == 0 else "absent", "col": c, "row": r,
                          "confidence": k} for n, s, c, r, k in zip(data.paths, data.status, cols, rows, conf, strict=True)]
    return out
