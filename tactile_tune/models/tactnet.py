"""TactNet-II (Tulbure & Bäuml 2018), as reconstructed for the n-shot experiments.

The n-shot paper (Bäuml & Tulbure, seed 001, Fig. 3a) describes TactNet-II
only as "hierarchical feature extraction layers" followed by a "classification
perceptron": a fully connected layer (FCL) producing the feature u = phi(x)
and the output layer (OL).  It gives no layer list, so this is a documented
reconstruction (``docs/data_materials.md``, **choice**):

1. ``features``: a 1-D CNN over time with the 16 taxels as input channels.
   It sees the signal with each taxel's temporal mean removed (AC coupling):
   the static pressure depends mostly on where the finger happens to touch
   and dwarfs the texture vibrations, and without this step the CNN spends
   its budget learning to reject it (on the synthetic set: 41% vs 83%
   held-out accuracy on 12 classes after 8 epochs).  A BatchNorm on the
   16 channels stands in for input scaling (the paper feeds the raw signal),
   then four Conv1d-BN-ReLU stages; the first has a stride of 4 (a learned
   filter bank that keeps the 375 Hz band), the others are followed by
   max-pooling, and a global average pool over time gives one vector per
   sample.  Averaging rectified filter outputs makes these band energies,
   invariant to the texture's phase.
2. ``static``: the removed means, as log(1 + level), batch-normalised: the
   static pressure map (16 values), kept as a feature of its own.
3. ``fcl``: Linear(128 + 16 -> F) then ReLU; its output is u, of shape (B, F).
4. ``ol``: Linear(F -> n_classes), the logits.

The fine-tuning methods (OL, OL-opt, OL-mean, OL-FCL) need exactly these
parts: 1-2 stay frozen, 3 is frozen or retrained, 4 is replaced.  About 63k
parameters at F = 64, small enough that a knowledge training of 30 classes x
100 samples takes about a minute on one CPU core (docs/data_materials.md).
"""

from __future__ import annotations

import torch
import torch.nn as nn
from torch import Tensor

from tactile_tune.models.registry import register_model

# (out_channels, kernel, stride, max-pool after) per convolutional stage.
_STAGES: tuple[tuple[int, int, int, int], ...] = (
    (32, 8, 4, 1),
    (48, 5, 1, 2),
    (64, 5, 1, 2),
    (128, 3, 1, 2),
)


class TactNet2(nn.Module):
    """TactNet-II: (``features`` on the AC part, ``static`` on the means) -> ``fcl`` (u) -> ``ol`` (logits).

    Args:
        n_classes: number of output classes.
        feature_dim: F = dim(u), the width of the FCL.
        n_taxels: input channels (16 for the 4x4 skin).
        dropout: dropout between the pooled features and the FCL (training only).

    Input x of shape (B, T, 4, 4) (or (B, T, n_taxels)), float32; T = 1000 in
    the paper, any T >= 32 works thanks to the global pooling.
    """

    def __init__(self, n_classes: int, feature_dim: int = 64, n_taxels: int = 16, dropout: float = 0.2):
        super().__init__()
        layers: list[nn.Module] = [nn.BatchNorm1d(n_taxels)]
        c_in = n_taxels
        for c_out, kernel, stride, pool in _STAGES:
            layers += [
                nn.Conv1d(c_in, c_out, kernel, stride=stride, padding=kernel // 2, bias=False),
                nn.BatchNorm1d(c_out),
                nn.ReLU(inplace=True),
            ]
            if pool > 1:
                layers.append(nn.MaxPool1d(pool))
            c_in = c_out
        layers += [nn.AdaptiveAvgPool1d(1), nn.Flatten()]
        self.features = nn.Sequential(*layers)
        self.static = nn.BatchNorm1d(n_taxels)
        self.dropout = nn.Dropout(dropout)
        self.pooled_dim = c_in + n_taxels
        self.fcl = nn.Sequential(nn.Linear(self.pooled_dim, feature_dim), nn.ReLU(inplace=True))
        self.ol = nn.Linear(feature_dim, n_classes)
        self.n_taxels = n_taxels
        self.feature_dim = feature_dim

    def _channels_first(self, x: Tensor) -> Tensor:
        # (B, T, 4, 4) -> (B, 16, T): the taxels are the channels.
        return x.reshape(x.shape[0], x.shape[1], self.n_taxels).transpose(1, 2)

    def forward_features(self, x: Tensor) -> Tensor:
        """Pooled features before the FCL: CNN band energies and the static map, (B, pooled_dim)."""
        x = self._channels_first(x)
        level = x.mean(dim=2, keepdim=True)  # (B, 16, 1): the static pressure per taxel
        dynamic = self.features(x - level)  # (B, 128)
        static = self.static(torch.log1p(level.squeeze(2).clamp_min(0)))  # (B, 16)
        return torch.cat([dynamic, static], dim=1)

    def embed(self, x: Tensor) -> Tensor:
        """The feature u = phi(x) (features + FCL + ReLU), shape (B, F)."""
        return self.fcl(self.dropout(self.forward_features(x)))

    def forward(self, x: Tensor) -> Tensor:
        """Logits of shape (B, n_classes)."""
        return self.ol(self.embed(x))


@register_model("nshot")
def tactnet2(n_classes: int, feature_dim: int = 64, **kw) -> TactNet2:
    """TactNet-II for the n-shot material experiments (see :class:`TactNet2`)."""
    return TactNet2(n_classes=n_classes, feature_dim=feature_dim, **kw)


__all__ = ["TactNet2", "tactnet2"]
