"""ResNets for 32x32 tactile-glove maps, with a shared per-frame trunk.

One :class:`ResNet` class and a table of configurations, as in torchvision's
``models/resnet.py`` (see ``docs/protocol_glove.md``, "Networks"):

- ``resnet10_v1``: the glove paper's network.  Its authors built it from ResNet18
  by turning the 7x7 stride-2 stem into a 3x3 stride-1 one and keeping two stages.
- ``resnet18``, ``resnet50``: the paper's baselines, the standard structures with
  the 7x7/2 stem and a 3x3/2 max-pool (32 -> 16 -> 8), then four stages
  (8 -> 8 -> 4 -> 2 -> 1).
- ``resnet18_3x3``, ``resnet50_3x3``: the same depths with ResNet10-v1's small stem,
  for the stem-versus-depth ablation.  They are not the paper's baselines.

Inputs are ``(B, N, 32, 32)``: N frames of one recording.  Every frame goes
through the same trunk (shared weights, run as one batch of ``B*N`` frames);
for N > 1 the N final feature maps are concatenated on channels, fused by a 1x1
conv back to the trunk width, and average-pooled (the STAG code's choice; its size grows
with N x C^2).  ``fusion="mean"`` averages the N maps instead: no parameters, the same
network at every N.  With N = 1 there is no fusion layer, so the network is exactly the
paper's.
"""

from __future__ import annotations

import torch
import torch.nn as nn

from tactile_tune.models.registry import FUSIONS, register_model


def conv3x3(cin: int, cout: int, stride: int = 1) -> nn.Conv2d:
    return nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False)


def conv1x1(cin: int, cout: int, stride: int = 1) -> nn.Conv2d:
    return nn.Conv2d(cin, cout, 1, stride=stride, bias=False)


class _Residual(nn.Module):
    """``relu(body(x) + shortcut(x))``, the body a chain of conv-BN pairs with a ReLU between them.

    BasicBlock and Bottleneck differ only in their convolutions, so they share this forward.
    The pairs keep torchvision's names (``conv1``, ``bn1``, ``conv2``, ...) and are built and
    registered in torchvision's order, so state_dict keys and the seeded weights are unchanged.
    """

    expansion = 1

    def __init__(self, convs: list[nn.Conv2d], shortcut: nn.Module):
        super().__init__()
        for i, conv in enumerate(convs, 1):
            self.add_module(f"conv{i}", conv)
            self.add_module(f"bn{i}", nn.BatchNorm2d(conv.out_channels))
        self.relu = nn.ReLU(inplace=True)
        self.shortcut = shortcut
        self.depth = len(convs)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = x
        for i in range(1, self.depth + 1):
            out = getattr(self, f"bn{i}")(getattr(self, f"conv{i}")(out))
            if i < self.depth:
                out = self.relu(out)
        return self.relu(out + self.shortcut(x))


class BasicBlock(_Residual):
    """Two 3x3 convolutions, the first with the stride."""

    expansion = 1

    def __init__(self, cin: int, width: int, stride: int = 1):
        super().__init__([conv3x3(cin, width, stride), conv3x3(width, width)], _shortcut(cin, width, stride))


class Bottleneck(_Residual):
    """1x1 down to ``width``, 3x3 with the stride, 1x1 up to ``width * 4``."""

    expansion = 4

    def __init__(self, cin: int, width: int, stride: int = 1):
        cout = width * self.expansion
        super().__init__(
            [conv1x1(cin, width), conv3x3(width, width, stride), conv1x1(width, cout)], _shortcut(cin, cout, stride)
        )


def _shortcut(cin: int, cout: int, stride: int) -> nn.Module:
    if stride == 1 and cin == cout:
        return nn.Identity()
    return nn.Sequential(conv1x1(cin, cout, stride), nn.BatchNorm2d(cout))


class ResNet(nn.Module):
    """A ResNet over N frames.

    Args:
        block: ``BasicBlock`` or ``Bottleneck``.
        layers: blocks per stage, e.g. ``[2, 2]`` for ResNet10-v1.
        widths: base width per stage; the first stage has stride 1, the others 2.
        n_frames: N, frames per input sample.
        dropout: applied after the first stage (the paper's position, p = 0.4 best).
        stem: ``"3x3"`` (conv 3x3/1, ResNet10-v1's) or ``"7x7"`` (conv 7x7/2, torchvision's);
            either is followed by BN, ReLU and a 3x3/2 max-pool.
    """

    def __init__(
        self,
        block,
        layers: list[int],
        widths: list[int],
        n_classes: int = 27,
        n_frames: int = 1,
        dropout: float = 0.0,
        stem: str = "3x3",
        fusion: str = "conv",
    ):
        super().__init__()
        if fusion not in FUSIONS:
            raise ValueError(f"unknown fusion {fusion!r}; known: {', '.join(FUSIONS)}")
        self.n_frames, self.fusion = n_frames, fusion
        first = conv3x3(1, 64) if stem == "3x3" else nn.Conv2d(1, 64, 7, stride=2, padding=3, bias=False)  # 32 -> 16
        self.stem = nn.Sequential(
            first,
            nn.BatchNorm2d(64),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(3, stride=2, padding=1),  # 3x3: 32 -> 16; 7x7: 16 -> 8
        )
        stages, cin = [], 64
        for i, (n_blocks, width) in enumerate(zip(layers, widths)):
            stride = 1 if i == 0 else 2
            blocks = []
            for j in range(n_blocks):
                blocks.append(block(cin, width, stride if j == 0 else 1))
                cin = width * block.expansion
            stages.append(nn.Sequential(*blocks))
            if i == 0:
                stages.append(nn.Dropout(dropout))
        self.trunk = nn.Sequential(self.stem, *stages)
        self.feature_dim = cin
        # 1x1 fusion of the N concatenated maps; absent for N = 1 (the paper's network) and for
        # the parameter-free mean over the frames' maps.
        self.fuse = (
            None
            if n_frames == 1 or fusion == "mean"
            else nn.Sequential(conv1x1(n_frames * cin, cin), nn.BatchNorm2d(cin), nn.ReLU(inplace=True))
        )
        self.pool = nn.AdaptiveAvgPool2d(1)
        self.fc = nn.Linear(cin, n_classes)
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")

    def forward_features(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` of shape (B, N, 32, 32) -> features of shape (B, feature_dim)."""
        b, n = x.shape[:2]
        maps = self.trunk(x.reshape(b * n, 1, *x.shape[2:]))  # all B*N frames as one batch
        if self.fuse is not None:
            maps = self.fuse(maps.reshape(b, n * maps.shape[1], *maps.shape[2:]))
        elif n > 1:
            if self.fusion != "mean":
                raise ValueError(f"a network built for {self.n_frames} frame(s) was given {n}")
            maps = maps.reshape(b, n, *maps.shape[1:]).mean(1)
        return self.pool(maps).flatten(1)

    def forward_head(self, features: torch.Tensor) -> torch.Tensor:
        return self.fc(features)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` of shape (B, N, 32, 32) -> logits of shape (B, n_classes)."""
        return self.forward_head(self.forward_features(x))


# cost: seconds per training sample relative to ResNet10-v1 at N = 1, measured on a CPU core in
# bf16 (docs/benchmarks.md, "Precision"); the ETA and the grid's trial order read their ratios.
@register_model("glove", cost=1)
def resnet10_v1(n_classes: int = 27, n_frames: int = 1, dropout: float = 0.4, fusion: str = "conv") -> ResNet:
    """The glove paper's ResNet10-v1: stem, 2x64 BasicBlocks, dropout, 2x128 BasicBlocks, FC."""
    return ResNet(BasicBlock, [2, 2], [64, 128], n_classes, n_frames, dropout, fusion=fusion)


@register_model("glove", cost=2)
def resnet18(n_classes: int = 27, n_frames: int = 1, dropout: float = 0.4, fusion: str = "conv") -> ResNet:
    """The paper's ResNet18 baseline: torchvision's stem (7x7/2 + max-pool) and BasicBlock [2,2,2,2]."""
    widths = [64, 128, 256, 512]
    return ResNet(BasicBlock, [2, 2, 2, 2], widths, n_classes, n_frames, dropout, stem="7x7", fusion=fusion)


@register_model("glove", cost=6)
def resnet50(n_classes: int = 27, n_frames: int = 1, dropout: float = 0.4, fusion: str = "conv") -> ResNet:
    """The paper's ResNet50 baseline: torchvision's stem (7x7/2 + max-pool) and Bottleneck [3,4,6,3]."""
    widths = [64, 128, 256, 512]
    return ResNet(Bottleneck, [3, 4, 6, 3], widths, n_classes, n_frames, dropout, stem="7x7", fusion=fusion)


@register_model("glove", cost=3)
def resnet18_3x3(n_classes: int = 27, n_frames: int = 1, dropout: float = 0.4, fusion: str = "conv") -> ResNet:
    """Ablation: ResNet18's stages behind ResNet10-v1's 3x3/1 stem (depth without the stem change)."""
    return ResNet(BasicBlock, [2, 2, 2, 2], [64, 128, 256, 512], n_classes, n_frames, dropout, fusion=fusion)


@register_model("glove", cost=10)
def resnet50_3x3(n_classes: int = 27, n_frames: int = 1, dropout: float = 0.4, fusion: str = "conv") -> ResNet:
    """Ablation: ResNet50's stages behind ResNet10-v1's 3x3/1 stem."""
    return ResNet(Bottleneck, [3, 4, 6, 3], [64, 128, 256, 512], n_classes, n_frames, dropout, fusion=fusion)
