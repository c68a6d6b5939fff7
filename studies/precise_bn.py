"""What does precise BN change?  Test top-1 scored with the running BatchNorm statistics training
left, against the same weights after precise BN (the trainable's way), paired by seed.

Question: how far does the paper's way of scoring, with the running BatchNorm averages, fall
below the trainable's precise BN on the same weights?

Answer (2026-12-25, 2-core AMD EPYC, avx512_bf16, no AMX, bf16; ResNet10-v1, N = 1, 5 seeds):
precise BN scores higher at every epoch measured, +18.2 and +21.5 points after 1 and 2 epochs and
+7.8 to +11.0 from 5 to 8, all resolved; after one epoch the running averages score 3.7%, chance.
The trainable keeps precise BN, a deviation from the paper (table in docs/protocol_glove.md).

Neither the glove paper nor STAG's code re-estimates BatchNorm statistics before evaluating: they
score with the running averages.  The trainable does (``trainables/glove.py``, ``precise_bn``;
``models/batchnorm.py`` says why).  For each seed, ResNet10-v1 is trained as a trial trains it
(the quick set, lr 1e-3 with the paper's period of 1000, batch 64, dropout 0.4, the default
split) in the precision glove's ``auto`` resolves to on this CPU, and after each of the
``--epochs`` epochs its test set is scored both ways (every test anchor, the trial's random
frames), on a copy of the weights, so both ways see the same network.  Printed per epoch:
each way's mean test top-1, and precise BN minus running, the mean and its Student t 95%
interval in points.

    python studies/precise_bn.py [--n-frames 1] [--epochs 3] [--seeds 5] [--cache .tactile_tune]
"""

from __future__ import annotations

import argparse
import copy
from pathlib import Path

import numpy as np
import torch

from tactile_tune.checkpoints import build_model
from tactile_tune.configs import GloveTrial
from tactile_tune.data.glove_synth import synthetic_dataset
from tactile_tune.glove_bundle import prepare_bundle
from tactile_tune.reports.stats import summarize
from tactile_tune.runtime import autocast, resolve_precision
from tactile_tune.trainables.glove import (
    CHANNELS_LAST_ON_CPU,
    GLOVE_BF16_PATHS,
    evaluate,
    lr_factor,
    precise_bn,
    train_epoch,
)

CPU = torch.device("cpu")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n-frames", type=int, default=1)
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--cache", default=".tactile_tune")
    a = ap.parse_args()
    torch.set_num_threads(1)
    precision = resolve_precision("auto", CPU, GLOVE_BF16_PATHS)
    cache = Path(a.cache)
    ds = synthetic_dataset(cache / "data", profile="quick")
    bundle = prepare_bundle(ds, "by_recording", {a.n_frames}, 0, {"val": None, "test": None}, cache)
    x = torch.from_numpy(bundle.x)
    scaler = torch.amp.GradScaler("cuda", enabled=False)
    top1 = {(e, way): [] for e in range(1, a.epochs + 1) for way in ("running", "precise")}
    for seed in range(a.seeds):
        cfg = GloveTrial.of(
            arch="resnet10_v1",
            lr=1e-3,
            epochs=a.epochs,
            batch_size=64,
            dropout=0.4,
            n_frames=a.n_frames,
            lr_period=1000.0,
            seed=seed,
        )
        torch.manual_seed(seed)
        model = build_model(cfg, bundle.n_classes)
        if "resnet10_v1" in CHANNELS_LAST_ON_CPU.get(precision, ()):
            model = model.to(memory_format=torch.channels_last)
        opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, fused=True)
        sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda ep: lr_factor(ep, 1000))
        for e in range(a.epochs):
            train_epoch(model, opt, scaler, bundle, x, cfg, e, CPU, precision)
            sched.step()
            for way in ("running", "precise"):
                scored = copy.deepcopy(model)
                with autocast(CPU, precision):  # as the trial: precise BN and scoring in its precision
                    if way == "precise":
                        precise_bn(scored, bundle, x, cfg, e, CPU)
                    m = evaluate(scored, bundle, x, cfg, CPU, False, parts=("test",), cluster=False)
                top1[(e + 1, way)].append(m["test_top1"])
        print(f"seed {seed}: " + ", ".join(f"{k}: {100 * v[-1]:.1f}" for k, v in top1.items()), flush=True)
    print(f"ResNet10-v1, N = {a.n_frames}, {precision}, {a.seeds} seeds, test top-1 %")
    print("| epoch | running statistics | precise BN | precise − running [95% CI] |")
    print("|---|---|---|---|")
    for e in range(1, a.epochs + 1):
        r, p = 100 * np.array(top1[(e, "running")]), 100 * np.array(top1[(e, "precise")])
        d = summarize(p - r)
        ci = f"[{d['mean'] - d['ci95']:+.1f}, {d['mean'] + d['ci95']:+.1f}]"
        print(f"| {e} | {r.mean():.1f} | {p.mean():.1f} | {d['mean']:+.1f} {ci} |")


if __name__ == "__main__":
    main()
