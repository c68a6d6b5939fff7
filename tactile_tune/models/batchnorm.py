"""BatchNorm statistics recomputed with a network's final weights ("precise BN", as in pycls/fvcore).

BatchNorm's running averages lag the weights: they start at mean 0 and variance 1 and move
by ``momentum`` per step.  When training stops early (a few dozen steps of a quick profile,
NK's few steps on six samples) they have not converged, and where the inputs' variance is
far from 1 (normalised glove maps are mostly zeros, near 1e-4 per pixel) an evaluation in
eval mode collapses to one class.  One pass over training data with cumulative averaging
gives the exact statistics of that data under the final weights.  Neither paper's code does
this; on the quick glove set it adds 8 to 22 points of test top-1 over the running averages
through 8 epochs (docs/protocol_glove.md, "Deviation").
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import torch
from torch import Tensor, nn


@torch.no_grad()
def recalibrate_batchnorm(
    net: nn.Module, batches: Iterable[Tensor], forward: Callable[[Tensor], object] | None = None
) -> None:
    """Recompute every BatchNorm's running statistics over ``batches``, then keep them.

    ``forward`` (default: ``net`` itself) is what runs a batch, e.g. ``net.forward_features``
    where the head is not needed.  The net is left in train mode; each BatchNorm's momentum
    is restored afterwards.  A net without BatchNorm is left untouched, and ``batches`` unread.
    """
    bns = [m for m in net.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]
    if not bns:
        return
    saved = [m.momentum for m in bns]
    for m in bns:
        m.reset_running_stats()
        m.momentum = None  # cumulative average over the batches below
    net.train()
    run = net if forward is None else forward
    for batch in batches:
        run(batch)
    for m, mom in zip(bns, saved):
        m.momentum = mom


class FP32BatchNorm2d(nn.BatchNorm2d):
    """BatchNorm2d that normalises in fp32 under autocast: its input is cast up, its output stays
    fp32 (the next convolution casts it back down).  The same parameters and state dict."""

    def forward(self, x: Tensor) -> Tensor:
        with torch.autocast(x.device.type, enabled=False):
            return super().forward(x.float())


def batchnorm_in_fp32(net: nn.Module) -> nn.Module:
    """Every BatchNorm2d of ``net`` computes in fp32 under autocast from now on (in place)."""
    for m in net.modules():
        if type(m) is nn.BatchNorm2d:
            m.__class__ = FP32BatchNorm2d
    return net
