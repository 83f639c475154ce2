r"""Plain-torch U-Nets for tip heatmaps (no torchvision / smp).

* :class:`LiteUNet` (default, "lite"): a stride-4 stem (two 3×3 stride-2 convs) followed by a
  4-level U-Net with channels 16-32-64-128, two conv-BN-ReLU per level, max-pool down, nearest
  up, concatenated skips; 1×1 head. The heatmap is at ¼ of the input (144×144 for a 576² input).
  ≈ 0.49 M parameters, ≈ 0.9 GMAC at 576².
* :class:`ResNet18UNet` ("resnet18"): the paper's network, architecturally identical to
  ``smp.Unet('resnet18', classes=1)`` (torchvision ResNet-18 encoder, decoder channels
  256-128-64-32-16, full-resolution 3×3 head); 14 328 209 parameters. No ImageNet weights are
  downloaded (random init).

Both return logits of shape (B, 1, H/stride, W/stride) and expose ``stride``.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F


def conv_bn_relu(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


def double_conv(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(conv_bn_relu(cin, cout), conv_bn_relu(cout, cout))


class LiteUNet(nn.Module):
    """Lite U-Net with an early-downsampling stem (stride 2**stem_convs)."""

    def __init__(self, channels: tuple[int, ...] = (16, 32, 64, 128), stem_convs: int = 2) -> None:
        super().__init__()
        self.stride = 2 ** stem_convs
        c0 = channels[0]
        self.stem = nn.Sequential(*[conv_bn_relu(3 if i == 0 else c0, c0, 2) for i in range(stem_convs)])
        self.down = nn.ModuleList([double_conv(c0, c0)] +
                                  [double_conv(a, b) for a, b in zip(channels[:-1], channels[1:], strict=False)])
        self.up = nn.ModuleList([double_conv(b + a, a) for a, b in zip(channels[:-1], channels[1:], strict=False)][::-1])
        self.head = nn.Conv2d(c0, 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.stem(x)
        skips = []
        for i, block in enumerate(self.down):
            x = block(x if i == 0 else F.max_pool2d(x, 2))
            skips.append(x)
        skips.pop()
        for block in self.up:
            s = skips.pop()
            x = F.interpolate(x, size=s.shape[-2:], mode="nearest")
            x = block(torch.cat([x, s], 1))
        return self.head(x)


class BasicBlock(nn.Module):
    """torchvision's ResNet BasicBlock."""

    def __init__(self, cin: int, cout: int, stride: int = 1) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.downsample = None
        if stride != 1 or cin != cout:
            self.downsample = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        idt = x if self.downsample is None else self.downsample(x)
        y = F.relu(self.bn1(self.conv1(x)), inplace=True)
        return F.relu(self.bn2(self.conv2(y)) + idt, inplace=True)


class ResNet18UNet(nn.Module):
    """smp.Unet('resnet18', classes=1) equivalent: features at strides 2, 4, 8, 16, 32."""

    stride = 1

    def __init__(self, decoder: tuple[int, ...] = (256, 128, 64, 32, 16)) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(3, 64, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        widths = [(64, 64, 1), (64, 128, 2), (128, 256, 2), (256, 512, 2)]
        self.layers = nn.ModuleList([nn.Sequential(BasicBlock(a, b, s), BasicBlock(b, b)) for a, b, s in widths])
        enc = [512, 256, 128, 64, 64, 0]  # deepest first; the last block has no skip
        ins = [enc[0]] + list(decoder[:-1])
        self.blocks = nn.ModuleList([double_conv(i + s, o) for i, s, o in zip(ins, enc[1:], decoder, strict=False)])
        self.head = nn.Conv2d(decoder[-1], 1, 3, 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f0 = F.relu(self.bn1(self.conv1(x)), inplace=True)  # stride 2
        feats = [f0]
        y = F.max_pool2d(f0, 3, 2, 1)
        for layer in self.layers:
            y = layer(y)
            feats.append(y)
        skips = feats[:-1][::-1] + [None]  # 256@16, 128@8, 64@4, 64@2, none@1
        for block, s in zip(self.blocks, skips, strict=False):
            y = F.interpolate(y, scale_factor=2.0, mode="nearest")
            if s is not None:
                y = torch.cat([y, s], 1)
            y = block(y)
        return self.head(y)


MODELS = {"lite": LiteUNet, "resnet18": ResNet18UNet}


def build(name: str = "lite", **kwargs) -> nn.Module:
    """Construct a model by name ("lite" or "resnet18")."""
    if name not in MODELS:
        raise ValueError(f"unknown model {name!r}; choose from {sorted(MODELS)}")
    return MODELS[name](**kwargs)


def load_checkpoint(path: str) -> tuple[nn.Module, dict]:
    """``(network with its trained weights, the checkpoint dict)`` of a ``.pt`` written by
    :func:`controller.tracker.train.save_weights` (keys ``model``, ``state_dict``, ``threshold``, ``stride``,
    ``mean``, ``std``, optional ``platt``)."""
    ck = torch.load(path, map_location="cpu", weights_only=True)
    model = build(ck["model"])
    model.load_state_dict(ck["state_dict"])
    return model, ck


def n_params(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
