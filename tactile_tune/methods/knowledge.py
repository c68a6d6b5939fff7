"""Training on the knowledge set: TactNet-II for classification, and the Siamese twin.

Bäuml & Tulbure (seed 001), Sec. III: the knowledge network is TactNet-II
trained once per split on all samples of the C~ = 30 knowledge classes; the
Siamese method (Koch et al. 2015) trains the same architecture as twin
networks on pairs with the contrastive loss

    E = (1 - t) d^2 + t max(0, eps - d)^2,   t = 0 same class, t = 1 different,

with half of the pairs from the same class and half from different classes.
Both are deterministic from their seed.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import Tensor

from tactile_tune.methods.base import seeded
from tactile_tune.models.batchnorm import recalibrate_batchnorm
from tactile_tune.models.tactnet import TactNet2, tactnet2
from tactile_tune.runtime import autocast

EpochCallback = Callable[[int, float], None]


def train_knowledge(
    x: Tensor,
    y: Tensor,
    n_classes: int,
    epochs: int,
    lr: float,
    l2: float,
    seed: int,
    device: torch.device | str = "cpu",
    batch_size: int = 64,
    feature_dim: int = 64,
    on_epoch: EpochCallback | None = None,
    precision: str = "fp32",
) -> TactNet2:
    """Train TactNet-II with Adam and cross entropy in shuffled minibatches.

    The learning rate decays from ``lr`` to 0 on a cosine over all steps.

    Args:
        x: samples, shape (N, T, 4, 4).
        y: labels, shape (N,), in 0..n_classes-1.
        n_classes: width of the output layer.
        epochs, lr: the Adam budget; ``l2`` is its weight decay.
        seed: seeds the initialisation, dropout and the shuffling.
        on_epoch: called as ``on_epoch(epoch, mean_loss)`` after each epoch.
        precision: ``fp32`` or ``bf16`` (autocast of the forward pass and the loss).

    Returns:
        the trained net in eval mode on ``device``, BatchNorm statistics
        recomputed on ``x`` with the final weights.
    """
    device = torch.device(device)
    with seeded(seed):
        net = tactnet2(n_classes, feature_dim=feature_dim).to(device)
        opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=l2)
        gen = torch.Generator().manual_seed(seed)
        n = x.shape[0]
        bs = max(1, min(batch_size, n))
        steps = epochs * -(-n // bs)
        # Cosine decay to 0 over the budget: a short fixed budget ends converged.
        sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda k: 0.5 * (1 + math.cos(math.pi * k / steps)))
        for epoch in range(epochs):
            net.train()
            order = torch.randperm(n, generator=gen)
            total = 0.0
            for i in range(0, n, bs):
                idx = order[i : i + bs]
                xb, yb = x[idx].to(device), y[idx].to(device)
                with autocast(device, precision):
                    loss = F.cross_entropy(net(xb), yb)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                sched.step()
                total += float(loss.detach()) * idx.numel()
            if on_epoch is not None:
                on_epoch(epoch, total / n)
        _recalibrate(net, x, device)
    return net.eval()


L2_HOLDOUT = 0.2  # the share of each knowledge class held out to score an L2 value


def holdout_rows(y: Tensor, share: float, seed: int) -> tuple[Tensor, Tensor]:
    """(train, validation) row indices: ``share`` of each class's samples (at least one) held out."""
    gen = torch.Generator().manual_seed(seed)
    train, val = [], []
    for c in torch.unique(y).tolist():
        idx = torch.nonzero(y == c).flatten()
        idx = idx[torch.randperm(idx.numel(), generator=gen)]
        k = max(1, round(share * idx.numel())) if idx.numel() > 1 else 0
        val.append(idx[:k])
        train.append(idx[k:])
    return torch.sort(torch.cat(train)).values, torch.sort(torch.cat(val)).values


def search_l2(
    x: Tensor,
    y: Tensor,
    n_classes: int,
    grid: list[float] | tuple[float, ...],
    epochs: int,
    lr: float,
    seed: int,
    device: torch.device | str = "cpu",
    feature_dim: int = 64,
    precision: str = "fp32",
) -> tuple[float, dict[float, float]]:
    """TactNet-II's default L2, searched on the knowledge set alone.

    Bäuml & Tulbure (seed 001), Fig. 5: the default strength is "found by hyperparameter
    search for training on the knowledge set".  Each value of ``grid`` trains TactNet-II for
    ``epochs`` on the knowledge samples less a held-out ``L2_HOLDOUT`` of each class, and is
    scored by its accuracy on the held-out rest.  ``x, y`` must be the knowledge set only.

    Returns:
        (the best value, {value: held-out accuracy}); ties keep the smaller value.
    """
    train, val = holdout_rows(y, L2_HOLDOUT, seed)
    scores: dict[float, float] = {}
    for l2 in sorted(grid):
        net = train_knowledge(
            x[train], y[train], n_classes, epochs, lr, l2, seed, device, feature_dim=feature_dim, precision=precision
        )
        with torch.no_grad():
            pred = torch.cat([net(x[val[i : i + 256]].to(device)).argmax(1).cpu() for i in range(0, val.numel(), 256)])
        scores[float(l2)] = float((pred == y[val]).float().mean())
    best = max(scores, key=lambda v: (scores[v], -v))
    return best, scores


def train_siamese(
    x: Tensor,
    y: Tensor,
    epochs: int,
    pairs_per_epoch: int,
    margin: float,
    seed: int,
    device: torch.device | str = "cpu",
    lr: float = 1e-3,
    batch_size: int = 64,
    feature_dim: int = 64,
    on_epoch: EpochCallback | None = None,
    precision: str = "fp32",
) -> TactNet2:
    """Train the Siamese twin (one TactNet-II, shared weights) with the contrastive loss.

    Each epoch draws ``pairs_per_epoch`` fresh pairs, half same-class, half
    different-class (the paper used 27,000).  ``margin`` is eps.

    Returns:
        the twin in eval mode; use its ``embed(x)`` (shape (B, F)) as the
        matching feature.  Its output layer is unused.
    """
    device = torch.device(device)
    n_classes = int(y.max().item()) + 1
    with seeded(seed):
        net = tactnet2(n_classes, feature_dim=feature_dim).to(device)
        opt = torch.optim.Adam(net.parameters(), lr=lr)
        gen = torch.Generator().manual_seed(seed)
        bs = max(2, batch_size)
        for epoch in range(epochs):
            net.train()
            left, right, t = sample_pairs(y, pairs_per_epoch, gen)
            order = torch.randperm(left.numel(), generator=gen)
            total = 0.0
            for i in range(0, left.numel(), bs):
                idx = order[i : i + bs]
                k = idx.numel()
                # One forward pass over both sides keeps the BatchNorm statistics shared.
                with autocast(device, precision):
                    u = net.embed(torch.cat([x[left[idx]], x[right[idx]]]).to(device))
                loss = contrastive_loss(u[:k].float(), u[k:].float(), t[idx].to(device), margin)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                total += float(loss.detach()) * k
            if on_epoch is not None:
                on_epoch(epoch, total / max(1, left.numel()))
        _recalibrate(net, x, device)
    return net.eval()


def contrastive_loss(u1: Tensor, u2: Tensor, t: Tensor, margin: float) -> Tensor:
    """Mean of ``(1-t) d^2 + t max(0, eps-d)^2`` with d the Euclidean distance.

    Args:
        u1, u2: features of the two sides, shape (B, F).
        t: 0 for a same-class pair, 1 for a different-class pair, shape (B,).
    """
    d2 = ((u1 - u2) ** 2).sum(dim=1)
    d = torch.sqrt(d2 + 1e-12)  # the epsilon keeps the gradient finite at d = 0
    t = t.to(u1.dtype)
    return ((1 - t) * d2 + t * F.relu(margin - d) ** 2).mean()


def sample_pairs(y: Tensor, n_pairs: int, gen: torch.Generator) -> tuple[Tensor, Tensor, Tensor]:
    """Draw ``n_pairs`` index pairs, the first half same-class, the rest different-class.

    Returns:
        (left, right, t), each of shape (n_pairs,); t = 0 same class, 1 different.
    """
    order = torch.argsort(y, stable=True)
    counts = torch.bincount(y)
    start = torch.cumsum(counts, 0) - counts
    classes = torch.nonzero(counts >= 2).flatten()
    n_classes = counts.numel()
    n_same = n_pairs // 2
    n_diff = n_pairs - n_same

    c = classes[torch.randint(classes.numel(), (n_same,), generator=gen)]
    r1 = (torch.rand(n_same, generator=gen) * counts[c]).long()
    # A second, distinct position within the same class.
    r2 = (r1 + 1 + (torch.rand(n_same, generator=gen) * (counts[c] - 1)).long()) % counts[c]
    same_l, same_r = order[start[c] + r1], order[start[c] + r2]

    c1 = torch.randint(n_classes, (n_diff,), generator=gen)
    c2 = (c1 + 1 + torch.randint(n_classes - 1, (n_diff,), generator=gen)) % n_classes
    p1 = (torch.rand(n_diff, generator=gen) * counts[c1]).long()
    p2 = (torch.rand(n_diff, generator=gen) * counts[c2]).long()
    diff_l, diff_r = order[start[c1] + p1], order[start[c2] + p2]

    t = torch.cat([torch.zeros(n_same, dtype=torch.long), torch.ones(n_diff, dtype=torch.long)])
    return torch.cat([same_l, diff_l]), torch.cat([same_r, diff_r]), t


def _recalibrate(net: TactNet2, x: Tensor, device: torch.device, batch_size: int = 256) -> None:
    """Precise BN on ``x`` with the final weights, then eval mode.

    With tiny training sets (NK trains on 6 samples for a few steps) the running averages
    have not converged when training stops.  Shuffled batches: a class-sorted ``x`` would
    give class-pure batches whose within-batch variances miss the between-class spread.
    """
    order = torch.randperm(x.shape[0], generator=torch.Generator().manual_seed(0))
    batches = (x[order[i : i + batch_size]].to(device) for i in range(0, x.shape[0], batch_size))
    recalibrate_batchnorm(net, batches, net.forward_features)
    net.eval()
