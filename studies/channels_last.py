"""channels_last for the glove trainable: its speed, and whether it moves results.

Question: does training ResNet10-v1 in channels_last make a glove trial faster, and does it move
its results more than a change of seed does?

Answer (2026-12-15, quick data, 3 epochs x 3 seeds, alternating): it trains 1.20x faster (1.91 ->
1.59 s an epoch); test top-1 per seed went from 0.191 / 0.210 / 0.148 to 0.173 / 0.167 / 0.173,
the largest change 0.043 against a seed-to-seed sd of 0.032: no shift resolved at 3 seeds.  Kept:
ResNet10-v1 trains in channels_last on a CPU (``CHANNELS_LAST_ON_CPU``, trainables/glove.py;
docs/benchmarks.md).

Trains the same configurations (quick data, ResNet10-v1 by default) with the
trainable's own epoch, precise-BN and evaluation code, in the default memory
format and in ``channels_last``, for several seeds, alternating the two.  Prints

* training seconds per epoch of each format, and their ratio;
* the test top-1 of each (format, seed), and the largest change that the
  format makes against the spread between seeds.

    python studies/channels_last.py [--arch resnet10_v1] [--frames 1] [--epochs 3] [--seeds 3]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch

from tactile_tune.checkpoints import build_model
from tactile_tune.configs import GloveTrial
from tactile_tune.data.glove_synth import synthetic_dataset
from tactile_tune.glove_bundle import prepare_bundle
from tactile_tune.trainables.glove import evaluate, precise_bn, train_epoch


def train(bundle, x, cfg: GloveTrial, channels_last: bool) -> tuple[float, float]:
    """(training seconds per epoch, final test top-1) of one configuration."""
    torch.manual_seed(cfg.seed)
    model = build_model(cfg, bundle.n_classes)
    if channels_last:
        model = model.to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    scaler = torch.amp.GradScaler("cuda", enabled=False)
    spent = 0.0
    for epoch in range(cfg.epochs):
        t = time.perf_counter()
        train_epoch(model, opt, scaler, bundle, x, cfg, epoch, torch.device("cpu"), "fp32")
        spent += time.perf_counter() - t
        precise_bn(model, bundle, x, cfg, epoch, "cpu")
    return spent / cfg.epochs, evaluate(model, bundle, x, cfg, "cpu", keep_confusion=False)["test_top1"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--arch", default="resnet10_v1")
    ap.add_argument("--frames", type=int, default=1)
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--cache", default=".tactile_tune")
    a = ap.parse_args()
    torch.set_num_threads(1)
    ds = synthetic_dataset(Path(a.cache) / "data", profile="quick")
    bundle = prepare_bundle(ds, "by_recording", {a.frames}, 0, {"val": None, "test": None}, Path(a.cache))
    x = torch.from_numpy(bundle.x)
    times = {False: [], True: []}
    top1 = {False: [], True: []}
    for seed in range(a.seeds):
        cfg = GloveTrial.of(
            arch=a.arch,
            lr=1e-3,
            epochs=a.epochs,
            batch_size=32,
            dropout=0.4,
            n_frames=a.frames,
            lr_period=1000.0,
            seed=seed,
            samples_per_epoch=384,
        )
        for fmt in (False, True):
            s, acc = train(bundle, x, cfg, fmt)
            times[fmt].append(s)
            top1[fmt].append(acc)
    d, c = statistics.median(times[False]), statistics.median(times[True])
    print(f"{a.arch} N={a.frames}, {a.epochs} epochs x {a.seeds} seeds, 1 thread")
    print(f"training s/epoch: default {d:.2f}, channels_last {c:.2f}: {d / c:.2f}x faster")
    print("test top-1 per seed, default:      " + " ".join(f"{v:.3f}" for v in top1[False]))
    print("test top-1 per seed, channels_last: " + " ".join(f"{v:.3f}" for v in top1[True]))
    change = max(abs(p - q) for p, q in zip(top1[False], top1[True]))
    spread = statistics.stdev(top1[False]) if a.seeds > 1 else float("nan")
    print(f"largest change from the format: {change:.3f}; std between seeds: {spread:.3f}")


if __name__ == "__main__":
    main()
