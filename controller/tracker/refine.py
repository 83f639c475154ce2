r"""The second look: a small U-Net on a full-resolution crop around the first network's peak.

The first network (:class:`~controller.tracker.infer.TipTracker`) sees the frame at 576×576, a
third of the 1920×1080 camera's columns; its peak is near the tip far more often than its
confidence says so over photographs (README, "Where the misses are"). :class:`TipRefiner` cuts a
``crop``×``crop`` window of the **full-resolution** frame centred on that peak (zeros outside the
image: the border is visible to it) and runs a second heatmap network on it (a
:class:`~controller.tracker.models.LiteUNet`, stride 4: one cell is 4 frame px). Its decoded
peak replaces the pixel; the confidence and ``visible`` stay the first network's (its own peak
mass did not separate tips from the hard negatives better, README). A refiner rides in the same
weights file as the first network (key ``refiner``), so a rig's ``tracker_weights`` names one file;
training: :mod:`.refine_train`.

Scale: the crop covers the same share of the field of view at any frame size: ``crop`` px of a
:data:`SCALE_WIDTH` (1920) px wide frame, the rendered camera's that the refiner learns on, so
``side = crop · W_f / 1920`` px of a frame ``W_f`` wide (80 px of the vision child's 960×540 frames),
resized to ``crop``. The rule depends on the frame only, not on a rig's intrinsics, so training on a
lab's images (``refine --data``), ``eval --data``, fine-tuning's validation and the live tracker crop
alike.

Pixels: the first network's (u, v) in ``K``'s centre-adjusted pixels is frame pixel (col, row) of a frame of
any size (:func:`frame_pixel`); crop pixel ``(x, y)`` (centres at integers) is frame pixel
``(x0 + (x + ½)·s − ½, …)`` with ``x0 = round(col) − side/2`` and ``s = side / crop`` (:func:`camera_crop`,
:meth:`TipRefiner.at`); the result maps back to ``K``'s centre-adjusted (u, v) with the frame's scale, as
:class:`~controller.tracker.roi.RoiTracker` does.
"""

from __future__ import annotations

import cv2
import numpy as np
import torch

from controller.control.measurement import TipSample
from controller.tracker import heatmaps

CROP = 160  # crop side [px of a SCALE_WIDTH-wide frame]
SCALE_WIDTH = 1920  # the frame width [px] at which the crop is CROP px of the frame (the rendered camera's)


def frame_pixel(sample: TipSample, shape, K) -> tuple[float, float]:
    """(col, row) [px] of the frame of ``shape`` (H_f, W_f, ...) at ``sample``'s (u, v) [K's centre-adjusted px]."""
    return ((sample.u + K.cx + 0.5) * int(shape[1]) / K.width - 0.5,
            (sample.v + K.cy + 0.5) * int(shape[0]) / K.height - 0.5)


def crop_origin(col: float, row: float, crop: int = CROP) -> tuple[int, int]:
    """Top-left frame pixel (x0, y0) of the ``crop``-px window centred on frame pixel (col, row)."""
    return int(round(col)) - crop // 2, int(round(row)) - crop // 2


def read_crop(read, shape, x0: int, y0: int, crop: int = CROP) -> np.ndarray:
    """The ``crop``×``crop`` BGR window at frame pixel (x0, y0), zeros where it leaves the frame of
    ``shape`` (H, W, ...); ``read((c0, r0, c1, r1))`` gives frame sub-rectangles (:meth:`RoiTracker.predict_from`)."""
    h, w = int(shape[0]), int(shape[1])
    out = np.zeros((crop, crop, 3), np.uint8)
    c0, r0, c1, r1 = max(x0, 0), max(y0, 0), min(x0 + crop, w), min(y0 + crop, h)
    if c1 > c0 and r1 > r0:
        out[r0 - y0:r1 - y0, c0 - x0:c1 - x0] = read((c0, r0, c1, r1))
    return out


def camera_crop(read, shape, col: float, row: float, crop: int = CROP):
    """The refiner's ``crop``×``crop`` input centred on frame pixel (col, row) of a frame of ``shape``
    (H_f, W_f, ...): a side of ``crop · W_f /`` :data:`SCALE_WIDTH` frame px (the same part of the scene at
    any frame size), resized to ``crop`` when that differs. Returns ``(img, x0, y0, s)``: crop pixel x is
    frame pixel ``x0 + (x + ½)·s − ½`` (the same in y)."""
    side = max(int(round(crop * int(shape[1]) / SCALE_WIDTH)), 1)
    x0, y0 = crop_origin(col, row, side)
    img = read_crop(read, shape, x0, y0, side)
    if side != crop:
        img = cv2.resize(img, (crop, crop), interpolation=cv2.INTER_LINEAR)
    return img, x0, y0, side / crop


def frame_reader(frame_bgr: np.ndarray):
    """``read(rect)`` over an image in memory: the sub-rectangle ``(c0, r0, c1, r1)`` [px], or the whole
    image for None (:meth:`~controller.tracker.roi.RoiTracker.predict_from`)."""
    return lambda rect: frame_bgr if rect is None else frame_bgr[rect[1]:rect[3], rect[0]:rect[2]]


class TipRefiner:
    """The crop network of a weights file's ``refiner`` entry (see the module doc).

    Args:
        net: the network (eval mode; :class:`~controller.tracker.infer.TipTracker` folds and traces it),
            (1, 3, crop, crop) -> (1, 1, crop/stride, crop/stride) logits.
        crop: crop side [px at the camera's full resolution]; stride: the network's output stride.
        mean, std: input normalisation (the first network's); bf16: bf16 autocast, as the first network.
    """

    def __init__(self, net, crop: int, stride: int, mean: float, std: float, bf16: bool = False) -> None:
        self.net, self.crop, self.stride = net, int(crop), int(stride)
        self.mean, self.std, self.bf16 = mean, std, bf16

    def logits(self, crops: np.ndarray) -> np.ndarray:
        """(B, crop, crop, 3) uint8 BGR crops -> (B, crop/stride, crop/stride) float32 logits."""
        x = torch.from_numpy(np.ascontiguousarray(crops)).permute(0, 3, 1, 2).float()
        x = ((x - self.mean) / self.std).contiguous(memory_format=torch.channels_last)
        with torch.inference_mode(), torch.autocast("cpu", torch.bfloat16, enabled=self.bf16):
            return self.net(x).float().numpy()[:, 0]

    def locate(self, z: np.ndarray) -> tuple[float, float]:
        """Logits of one crop -> the tip (x, y) [crop px] (:func:`~controller.tracker.heatmaps.decode`)."""
        gx, gy, _ = heatmaps.decode(z)
        return heatmaps.grid_to_input(gx, self.stride), heatmaps.grid_to_input(gy, self.stride)

    def at(self, read, shape, col: float, row: float) -> tuple[float, float]:
        """Frame pixel (col, row) of a frame of ``shape`` (H_f, W_f, 3) whose pixels ``read`` gives, looked
        at again: the refined frame pixel (col, row) [px] (crop and scale: the module doc)."""
        img, x0, y0, s = camera_crop(read, shape, col, row, self.crop)
        x, y = self.locate(self.logits(img[None])[0])
        return x0 + (x + 0.5) * s - 0.5, y0 + (y + 0.5) * s - 0.5

    def refine(self, first: TipSample, shape, read, K) -> tuple[float, float]:
        """The first network's pixel ``first`` (K's centre-adjusted px) looked at again in the frame of
        ``shape`` (H_f, W_f, 3) whose pixels ``read`` gives (:meth:`at`): the refined (u, v) [K's
        centre-adjusted px]. The frame may be of another size than K's (the vision child's 960×540)."""
        h_f, w_f = int(shape[0]), int(shape[1])
        col, row = self.at(read, shape, *frame_pixel(first, shape, K))
        return (float((col + 0.5) * K.width / w_f - 0.5 - K.cx),  # frame px -> K px
                float((row + 0.5) * K.height / h_f - 0.5 - K.cy))
