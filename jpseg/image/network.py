"""The 2D segmentation network: DeepLabV3+ in plain PyTorch (paper section 3.1).

encoder (output stride 16, plus stride-4 low-level features) → ASPP (image pooling, 1×1 and three
atrous 3×3 branches) → decoder (ASPP output upsampled to stride 4, concatenated with the projected
low-level features, two separable 3×3 convolutions) → the **256-channel feature map at 1/4 of the
input resolution** (what back-projection carries onto vertices) → 1×1 classifier to 20 classes.

Two encoders: ``small`` (the CPU default: MobileNetV2-style inverted residuals, narrow ASPP and
decoder) and ``large`` (ResNet-34-style basic blocks with a dilated last stage, ASPP and decoder of
256 channels as in the paper; for GPUs). No pretrained weights exist here: training starts from
scratch or from a jpseg weights file.

Cost (``count_flops``, convolutions only, 2 FLOPs per multiply-add; batch 1):

| encoder | parameters | GFLOPs 640×480 | GFLOPs 160×120 |
| --- | --- | --- | --- |
| small | 0.56 M | 4.40 | 0.28 |
| large | 22.5 M | 78.1 | 5.09 (≈18× the small one's work; meant for GPUs) |
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from jpseg.errors import InputError
from jpseg.image.config import ENCODERS, FEATURE_CHANNELS, NetworkConfig  # noqa: F401 (re-exported)
from jpseg.weights import load_weights


def _conv_bn(
    cin: int,
    cout: int,
    kernel: int = 3,
    stride: int = 1,
    dilation: int = 1,
    groups: int = 1,
    relu: bool = True,
) -> nn.Sequential:
    pad = dilation * (kernel // 2)
    layers: list[nn.Module] = [
        nn.Conv2d(cin, cout, kernel, stride, pad, dilation=dilation, groups=groups, bias=False),
        nn.BatchNorm2d(cout),
    ]
    if relu:
        layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


def separable(cin: int, cout: int, dilation: int = 1) -> nn.Sequential:
    """Depthwise 3×3 (atrous) then pointwise 1×1, each with BN and ReLU (DeepLab's separable conv)."""
    return nn.Sequential(_conv_bn(cin, cin, 3, 1, dilation, groups=cin), _conv_bn(cin, cout, 1))


class InvertedResidual(nn.Module):
    """MobileNetV2 block: 1×1 expand, depthwise 3×3 (stride or dilation), linear 1×1 project."""

    def __init__(self, cin: int, cout: int, stride: int = 1, dilation: int = 1, expand: int = 4):
        super().__init__()
        mid = cin * expand
        self.body = nn.Sequential(
            _conv_bn(cin, mid, 1),
            _conv_bn(mid, mid, 3, stride, dilation, groups=mid),
            _conv_bn(mid, cout, 1, relu=False),
        )
        self.skip = stride == 1 and cin == cout

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.body(x)
        return x + y if self.skip else y


class BasicBlock(nn.Module):
    """ResNet basic block (two 3×3 convolutions) with a projected shortcut where the shape changes."""

    def __init__(self, cin: int, cout: int, stride: int = 1, dilation: int = 1):
        super().__init__()
        self.body = nn.Sequential(
            _conv_bn(cin, cout, 3, stride, dilation), _conv_bn(cout, cout, 3, 1, dilation, relu=False)
        )
        self.shortcut = (
            _conv_bn(cin, cout, 1, stride, relu=False) if stride != 1 or cin != cout else nn.Identity()
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.body(x) + self.shortcut(x), inplace=True)


def _small_encoder() -> tuple[nn.Module, nn.Module, int, int]:
    """(to stride 4, stride 4 → 16, low-level channels, output channels)."""
    low = nn.Sequential(
        _conv_bn(3, 16, 3, 2),
        InvertedResidual(16, 16, expand=1),
        InvertedResidual(16, 24, stride=2),
        InvertedResidual(24, 24),
    )
    high = nn.Sequential(
        InvertedResidual(24, 32, stride=2),
        InvertedResidual(32, 32),
        InvertedResidual(32, 64, stride=2),
        InvertedResidual(64, 64),
        InvertedResidual(64, 64),
        # the stride stops at 16; the rest is atrous (rate 2), as DeepLab's exit flow
        InvertedResidual(64, 96, dilation=2),
        InvertedResidual(96, 96, dilation=2),
        InvertedResidual(96, 128, dilation=2),
    )
    return low, high, 24, 128


def _large_encoder() -> tuple[nn.Module, nn.Module, int, int]:
    def stage(cin: int, cout: int, blocks: int, stride: int = 1, dilation: int = 1) -> list[nn.Module]:
        return [BasicBlock(cin, cout, stride, dilation)] + [
            BasicBlock(cout, cout, 1, dilation) for _ in range(blocks - 1)
        ]

    low = nn.Sequential(_conv_bn(3, 32, 3, 2), _conv_bn(32, 64, 3), nn.MaxPool2d(3, 2, 1), *stage(64, 64, 3))
    high = nn.Sequential(*stage(64, 128, 4, 2), *stage(128, 256, 6, 2), *stage(256, 512, 3, dilation=2))
    return low, high, 64, 512


class ASPP(nn.Module):
    """Atrous spatial pyramid pooling: image pooling, 1×1, and separable 3×3 at each rate."""

    def __init__(self, cin: int, cout: int, rates: list[int], dropout: float):
        super().__init__()
        self.pool = nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Conv2d(cin, cout, 1, bias=False), nn.ReLU())
        self.branches = nn.ModuleList([_conv_bn(cin, cout, 1)] + [separable(cin, cout, r) for r in rates])
        self.project = nn.Sequential(
            _conv_bn(cout * (len(rates) + 2), cout, 1), nn.Dropout2d(dropout) if dropout else nn.Identity()
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        pooled = self.pool(x).expand(-1, -1, x.shape[2], x.shape[3])
        return self.project(torch.cat([pooled] + [b(x) for b in self.branches], dim=1))


class DeepLab(nn.Module):
    """DeepLabV3+; ``features`` gives the 256-d map at 1/4 resolution, ``forward`` the logits there."""

    def __init__(self, config: NetworkConfig | None = None):
        super().__init__()
        self.config = config or NetworkConfig()
        c = self.config
        if c.encoder not in ENCODERS:
            raise ValueError(f"encoder must be one of {ENCODERS}, got {c.encoder!r}")
        self.low, self.high, low_ch, high_ch = _small_encoder() if c.encoder == "small" else _large_encoder()
        self.aspp = ASPP(high_ch, c.aspp_channels, c.aspp_rates, c.dropout)
        self.low_project = _conv_bn(low_ch, c.low_level_channels, 1)
        self.decoder = nn.Sequential(
            separable(c.aspp_channels + c.low_level_channels, c.decoder_channels),
            separable(c.decoder_channels, c.feature_channels),
        )
        self.classifier = nn.Conv2d(c.feature_channels, c.num_classes, 1)
        nn.init.xavier_uniform_(self.classifier.weight)
        nn.init.zeros_(self.classifier.bias)

    @staticmethod
    def normalise_input(images: torch.Tensor) -> torch.Tensor:
        """uint8-range RGB (B, 3, H, W) → ``2/255·x − 1`` as DeepLab."""
        return images.float() * (2.0 / 255.0) - 1.0

    def features(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) RGB in 0..255 → (B, feature_channels, ⌈H/4⌉, ⌈W/4⌉) pre-classifier features."""
        low = self.low(self.normalise_input(images))
        high = self.aspp(self.high(low))
        high = F.interpolate(high, size=low.shape[2:], mode="bilinear", align_corners=False)
        return self.decoder(torch.cat([high, self.low_project(low)], dim=1))

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(features, logits), both at 1/4 resolution."""
        feats = self.features(images)
        return feats, self.classifier(feats)


@torch.no_grad()
def adapt_batchnorm(model: DeepLab, batches: Iterable[torch.Tensor]) -> DeepLab:
    """Re-estimate every BatchNorm's running mean and variance on ``batches`` of images (B, 3, H, W,
    0..255): the average over the batches of their statistics, weights unchanged. The model comes
    back in eval mode; what it was trained on is forgotten (test-time adaptation to one scene)."""
    norms = [m for m in model.modules() if isinstance(m, nn.BatchNorm2d)]
    for m in norms:
        m.reset_running_stats()
        m.momentum = None  # a cumulative average over the batches
    model.train()
    for m in model.modules():  # (dropout stays off: it would widen the statistics it is measured on)
        if isinstance(m, nn.Dropout2d | nn.Dropout):
            m.eval()
    for images in batches:
        model.features(images)
    for m in norms:
        m.momentum = 0.1
    return model.eval()


def build_network(config: NetworkConfig | dict[str, Any] | None = None) -> DeepLab:
    """A network from a config (or its dict as stored in a weights file)."""
    if isinstance(config, dict):
        config = NetworkConfig.from_dict(config)
    return DeepLab(config)


def count_flops(model: nn.Module, height: int, width: int) -> int:
    """Floating-point operations (2 per multiply-add) of convolutions for one RGB image, counted
    with hooks on a real forward pass (element-wise work such as BN and ReLU is not counted)."""
    total = 0

    def hook(module: nn.Conv2d, _inputs: Any, output: torch.Tensor) -> None:
        nonlocal total
        kh, kw = module.kernel_size
        total += 2 * output.numel() * (module.in_channels // module.groups) * kh * kw

    handles = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, nn.Conv2d)]
    try:
        was_training = model.training
        model.eval()
        with torch.inference_mode():
            model(torch.zeros(1, 3, height, width))
        model.train(was_training)
    finally:
        for h in handles:
            h.remove()
    return total


def network_from_weights(
    path: str | Path, device: torch.device | str = "cpu"
) -> tuple[DeepLab, dict[str, Any]]:
    """An eval-mode network from an ``image`` weights file, with the file's metadata."""
    state, meta = load_weights(path, "image", device)
    try:
        model = build_network(meta.get("config", {}).get("network"))
        model.load_state_dict(state)
    except (ValueError, TypeError, RuntimeError) as exc:
        raise InputError(f"weights do not match their network config ({type(exc).__name__})", path) from None
    return model.to(device).eval(), meta
