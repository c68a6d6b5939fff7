"""TactNet-II's knowledge training (the nshot trainable's loop) against a bare PyTorch loop.

Both sides train TactNet-II on split 0's knowledge set of the quick profile
(3,000 samples, batch 64, one thread), alternating rounds so that machine noise
hits both alike.  The trainable side is the real ``train_knowledge`` for two
epochs, timed from the end of its first epoch to the end of its second (the
net's build and the final BatchNorm pass are left out: they happen once per
training, not per epoch); the bare side is one epoch of
``loss = ce(model(xb), yb); backward; step`` over the same tensor, in shuffled
batches of the same size.

    python bench/tactnet_throughput.py [--rounds 3]

Target (issue 2's, for the glove trainable): trainable >= 0.95x the bare loop.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from targets import check, verdict

from tactile_tune.data.materials_synth import synthetic_materials
from tactile_tune.methods.knowledge import train_knowledge
from tactile_tune.models.tactnet import tactnet2
from tactile_tune.search_spaces.nshot import DEFAULTS, PROFILES, plan
from tactile_tune.trainables.nshot import class_rows
from tactile_tune.trials import draw_split


def quick_knowledge(cache: str):
    """Split 0's knowledge set of the quick profile: (trial config, knowledge classes, x, y)."""
    ds = synthetic_materials(Path(cache) / "data", samples_per_class=PROFILES["quick"].samples_per_class)
    _, know = draw_split(0, len(ds.classes))
    kx, ky = class_rows(torch.from_numpy(ds.X), ds.y, know)
    # L2 fixed at the profile's default (--set l2): the loops' speed does not depend on its value.
    return plan("quick", sets={"l2": DEFAULTS["l2"]}).trials[0].config, know, kx, torch.from_numpy(ky)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--cache", default=".tactile_tune")
    a = ap.parse_args()
    torch.set_num_threads(1)
    cfg, know, kx, ky = quick_knowledge(a.cache)
    n, bs = kx.shape[0], 64

    def trainable_epoch(r: int) -> float:
        ends: list[float] = []
        train_knowledge(
            kx,
            ky,
            len(know),
            2,
            cfg["knowledge_lr"],
            cfg["l2"],
            r,
            batch_size=bs,
            feature_dim=cfg["feature_dim"],
            on_epoch=lambda e, loss: ends.append(time.perf_counter()),
        )
        return ends[1] - ends[0]

    net = tactnet2(len(know), feature_dim=cfg["feature_dim"])
    opt = torch.optim.Adam(net.parameters(), lr=cfg["knowledge_lr"], weight_decay=cfg["l2"])

    def bare_epoch(r: int) -> float:
        net.train()
        order = torch.randperm(n, generator=torch.Generator().manual_seed(r))
        t = time.perf_counter()
        for i in range(0, n, bs):
            idx = order[i : i + bs]
            loss = F.cross_entropy(net(kx[idx]), ky[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        return time.perf_counter() - t

    times: dict[str, list[float]] = {"trainable": [], "bare": []}
    for r in range(a.rounds + 1):  # round 0 warms both up and is not counted
        for side, fn in (("trainable", trainable_epoch), ("bare", bare_epoch)):
            s = fn(r)
            if r:
                times[side].append(s)
    sps = {k: n / float(np.median(v)) for k, v in times.items()}
    ratio = sps["trainable"] / sps["bare"]
    print(
        f"tactnet2 batch={bs} threads=1: trainable (train_knowledge) {sps['trainable']:.0f} samples/s, "
        f"bare loop {sps['bare']:.0f} samples/s, ratio {ratio:.3f}"
    )
    check("knowledge training / bare loop samples/s", ratio, ">=", 0.95)
    verdict()


if __name__ == "__main__":
    main()
