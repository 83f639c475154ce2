r"""Inference: :class:`TipTracker` turns a full-resolution BGR frame into a tip pixel.

Pipeline: 1920×1080 BGR uint8 → INTER_AREA resize to 576×576 (the training pipeline) →
``(x − 127.5) / 64`` NCHW float32 in channels_last → U-Net under ``torch.inference_mode`` (BN
folded into the convs; bf16 autocast when enabled) → argmax + local soft-argmax on the heatmap →
full-resolution centre-adjusted (u, v) [px], confidence in [0, 1] (softmax mass around the peak,
null "no tip" bin included, then the weights' Platt calibration when they carry one: the probability
that the pixel is within 20 px of a visible tip, :mod:`.confidence`) and
``visible = confidence ≥ threshold``.

bf16: ``bf16=None`` (default) enables it only on CPUs with AMX-BF16, where it measured 1.5–2.5×
faster with unchanged accuracy (see the model card / bench); elsewhere fp32.
"""

from __future__ import annotations

import os
import warnings

import cv2
import numpy as np
import torch
from torch import nn

from controller.control.measurement import TipSample
from controller.kinematics.camera import DEFAULT_INTRINSICS, Intrinsics
from controller.tracker import heatmaps, models
from controller.tracker.confidence import apply_platt
from controller.tracker.refine import TipRefiner, frame_reader

DEFAULT_WEIGHTS = os.path.join(os.path.dirname(__file__), "weights", "lite.pt")
PHOTO_WEIGHTS = os.path.join(os.path.dirname(__file__), "weights", "lite_photo.pt")  # photo-trained, with a refiner


def has_amx() -> bool:
    """True when the CPU advertises AMX-BF16 (Linux /proc/cpuinfo)."""
    try:
        with open("/proc/cpuinfo") as f:
            return "amx_bf16" in f.read()
    except OSError:
        return False


def _fuse_pairs(seq: nn.Sequential) -> nn.Sequential:
    mods, new, i = list(seq), [], 0
    while i < len(mods):
        c = mods[i]
        if isinstance(c, nn.Conv2d) and i + 1 < len(mods) and isinstance(mods[i + 1], nn.BatchNorm2d):
            b = mods[i + 1]
            k = b.weight / torch.sqrt(b.running_var + b.eps)
            f = nn.Conv2d(c.in_channels, c.out_channels, c.kernel_size, c.stride, c.padding, bias=True)
            f.weight.data = (c.weight * k[:, None, None, None]).detach()
            cb = c.bias if c.bias is not None else torch.zeros_like(b.running_mean)
            f.bias.data = (b.bias + (cb - b.running_mean) * k).detach()
            new.append(f)
            i += 2
        else:
            new.append(c)
            i += 1
    return nn.Sequential(*new)


def fold_bn(module: nn.Module) -> nn.Module:
    """Fold every Conv2d directly followed by BatchNorm2d inside nn.Sequential containers (eval only)."""
    for name, child in list(module.named_children()):
        fold_bn(child)
        if isinstance(child, nn.Sequential):
            setattr(module, name, _fuse_pairs(child))
    return module


def traced(model: nn.Module, size: int, bf16: bool):
    """A traced, frozen TorchScript copy of ``model`` for (1, 3, size, size) inputs; None if tracing fails."""
    # TorchScript is deprecated in favour of torch.compile/export, which need a C++ tool chain and
    # minutes of compilation on this CPU; torch is pinned (2.13.0), where tracing still works.
    try:
        x = torch.zeros(1, 3, size, size).contiguous(memory_format=torch.channels_last)
        with torch.inference_mode(), torch.autocast("cpu", torch.bfloat16, enabled=bf16), \
                warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            net = torch.jit.freeze(torch.jit.trace(model, x, check_trace=False))
            net(x)  # the first calls optimise the graph
            net(x)
        return net
    except Exception:  # noqa: BLE001 - eager is always correct, only slower
        return None


def load_refiner(entry: dict, mean: float, std: float, bf16: bool, script: bool = True) -> TipRefiner:
    """The :class:`~controller.tracker.refine.TipRefiner` of a weights file's ``refiner`` entry (BN folded,
    channels_last, traced when ``script`` and tracing works); ``mean``, ``std``: the first network's
    input normalisation."""
    net = models.build(entry["model"])
    net.load_state_dict(entry["state_dict"])
    net = fold_bn(net.eval()).to(memory_format=torch.channels_last)
    crop = int(entry["crop"])
    return TipRefiner((traced(net, crop, bf16) if script else None) or net, crop, int(entry["stride"]), mean, std, bf16)


class TipTracker:
    """Load weights and predict the tip in full-resolution frames.

    Args:
        weights: path to a ``.pt`` written by :func:`controller.tracker.train.train` (default: the
            shipped ``weights/lite.pt``).
        threads: ``torch.set_num_threads`` value (1 leaves a core to a control loop; None: untouched).
        bf16: bf16 autocast; None = only when the CPU has AMX.
        threshold: visibility threshold on the confidence (default: the one stored with the weights).
        script: run a traced, frozen TorchScript copy of the network (one C++ call per frame that
            releases the GIL for the whole forward, so a control loop thread in the same process
            is not made to wait between layers; same numbers as eager). Falls back to eager.
    """

    def __init__(self, weights: str | None = None, threads: int | None = 1, bf16: bool | None = None,
                 threshold: float | None = None, K: Intrinsics = DEFAULT_INTRINSICS, size: int = 576,
                 script: bool = True) -> None:
        if threads is not None:
            torch.set_num_threads(threads)
        self.model, ck = models.load_checkpoint(weights or DEFAULT_WEIGHTS)
        self.model = fold_bn(self.model.eval()).to(memory_format=torch.channels_last)
        self.stride = int(ck["stride"])
        self.mean, self.std = float(ck["mean"]), float(ck["std"])
        self.threshold = float(ck["threshold"] if threshold is None else threshold)
        self.platt = ck.get("platt")  # confidence calibration (confidence.py); None: raw peak mass
        self.bf16 = has_amx() if bf16 is None else bool(bf16)
        self.K, self.size = K, size
        self.scripted = self._script() if script else None
        entry = ck.get("refiner")  # the second look on a full-resolution crop (refine.py), if the weights carry one
        self.refiner = None if entry is None else load_refiner(entry, self.mean, self.std, self.bf16, script)

    def _script(self, size: int | None = None):
        """Traced, frozen copy of the network for ``size``×``size`` inputs [px] (default: ``self.size``); None if tracing fails."""
        return traced(self.model, size or self.size, self.bf16)

    def preprocess(self, frame_bgr: np.ndarray) -> torch.Tensor:
        """Full-res BGR uint8 -> (1, 3, 576, 576) normalised channels_last tensor."""
        return self.to_input(cv2.resize(frame_bgr, (self.size, self.size), interpolation=cv2.INTER_AREA))

    def to_input(self, img: np.ndarray) -> torch.Tensor:
        """An already resized BGR uint8 image (H, W, 3) -> (1, 3, H, W) normalised channels_last tensor."""
        x = torch.from_numpy(img).permute(2, 0, 1)[None].float()
        return ((x - self.mean) / self.std).contiguous(memory_format=torch.channels_last)

    def heatmap(self, x: torch.Tensor, net=None) -> np.ndarray:
        """Network logits for a preprocessed batch, float32 (B, H/stride, W/stride); ``net``: another
        traced copy of the network for another input size (default this tracker's)."""
        if net is None:
            net = self.model if self.scripted is None else self.scripted
        with torch.inference_mode(), torch.autocast("cpu", torch.bfloat16, enabled=self.bf16):
            return net(x).float().numpy()[:, 0]

    def calibrated(self, raw: float) -> float:
        """Raw peak mass -> the confidence reported (the weights' Platt map, if any)."""
        return raw if self.platt is None else float(apply_platt(raw, self.platt))

    def decode(self, logits: np.ndarray) -> TipSample:
        """Heatmap logits -> full-resolution centre-adjusted result."""
        gx, gy, raw = heatmaps.decode(logits)
        conf = self.calibrated(raw)
        x = heatmaps.grid_to_input(gx, self.stride)
        y = heatmaps.grid_to_input(gy, self.stride)
        col = (x + 0.5) * self.K.width / self.size - 0.5
        row = (y + 0.5) * self.K.height / self.size - 0.5
        return TipSample(float(col - self.K.cx), float(row - self.K.cy), float(conf), bool(conf >= self.threshold))

    def refined(self, first: TipSample, shape, read) -> TipSample:
        """``first`` with the refiner's pixel when the weights carry one (:mod:`.refine`; confidence and
        ``visible`` are the first network's), else ``first``; ``read`` gives the frame's pixels
        (:meth:`~controller.tracker.roi.RoiTracker.predict_from`)."""
        if self.refiner is None:
            return first
        u, v = self.refiner.refine(first, shape, read, self.K)
        return first._replace(u=u, v=v)

    def predict(self, frame_bgr: np.ndarray) -> TipSample:
        """One full-resolution BGR frame (K.height × K.width × 3 uint8) -> :class:`~controller.control.measurement.TipSample`."""
        first = self.decode(self.heatmap(self.preprocess(frame_bgr))[0])
        return self.refined(first, frame_bgr.shape, frame_reader(frame_bgr))
