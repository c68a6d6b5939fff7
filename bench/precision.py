"""bf16 against fp32 on this CPU: the hardware ceiling, a training step, and scoring.

In one process, on one thread (a trial's setting on this machine):

1. the matrix-product rate (2048 x 2048) in fp32 and in bf16: the ceilings;
2. per network, a bare training step (forward, backward, fused Adam) in fp32 and
   under bf16 autocast, in the memory format the trainable uses for that
   precision: samples/s, the step's FLOPs (``FlopCounterMode``) and the achieved
   FLOP/s as a fraction of that precision's matmul rate;
3. scoring: samples/s of the eval forward pass in each precision, and how faithful
   bf16 scoring is: a ResNet10-v1 trained for ``--epochs`` on the quick synthetic
   set, its test top-1 and the share of test predictions that agree between fp32
   and bf16 scoring.

    python bench/precision.py [--batch 32] [--seconds 3] [--epochs 3]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from step_flops import matmul_rate
from targets import measure, verdict
from torch.utils.flop_counter import FlopCounterMode

from tactile_tune.checkpoints import build_model
from tactile_tune.configs import GloveTrial
from tactile_tune.data.glove_synth import synthetic_dataset
from tactile_tune.frames import random_selection
from tactile_tune.glove_bundle import prepare_bundle
from tactile_tune.models.registry import create_model
from tactile_tune.runtime import autocast, native_bf16
from tactile_tune.trainables.glove import CHANNELS_LAST_ON_CPU, precise_bn, train_epoch

CPU = torch.device("cpu")
CASES = [("resnet10_v1", 1), ("resnet10_v1", 3), ("resnet10_v1", 7), ("resnet18", 1), ("resnet50", 1)]


def _model(arch: str, n: int, precision: str) -> torch.nn.Module:
    m = create_model(arch, n_classes=27, n_frames=n, dropout=0.4)
    return m.to(memory_format=torch.channels_last) if arch in CHANNELS_LAST_ON_CPU.get(precision, ()) else m


def step_rate(arch: str, n: int, precision: str, batch: int, seconds: float) -> tuple[float, float]:
    """(samples/s, FLOPs per sample) of a bare training step."""
    torch.manual_seed(0)
    model = _model(arch, n, precision).train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, fused=True)
    x, y = torch.rand(batch, n, 32, 32), torch.randint(0, 27, (batch,))

    def step():
        with autocast(CPU, precision):
            loss = F.cross_entropy(model(x).float(), y)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    with FlopCounterMode(display=False) as fc:
        with autocast(CPU, precision):
            F.cross_entropy(model(x).float(), y).backward()
    flops = fc.get_total_flops() / batch
    for _ in range(3):
        step()
    reps, t = 0, time.perf_counter()
    while time.perf_counter() - t < seconds:
        step()
        reps += 1
    return reps * batch / (time.perf_counter() - t), flops


@torch.no_grad()
def score_rate(arch: str, n: int, precision: str, seconds: float) -> float:
    model = _model(arch, n, precision).eval()
    x = torch.rand(256, n, 32, 32)
    with autocast(CPU, precision):
        model(x)
        reps, t = 0, time.perf_counter()
        while time.perf_counter() - t < seconds:
            model(x)
            reps += 1
    return reps * 256 / (time.perf_counter() - t)


@torch.no_grad()
def faithfulness(epochs: int, cache: Path) -> dict:
    """Train ResNet10-v1 (N = 1, bf16) on the quick set; score its test set both ways."""
    ds = synthetic_dataset(cache / "data", profile="quick")
    bundle = prepare_bundle(ds, "by_recording", {1}, 0, {"val": None, "test": None}, cache)
    cfg = GloveTrial.of(
        arch="resnet10_v1", lr=1e-3, epochs=epochs, batch_size=64, dropout=0.4, n_frames=1, lr_period=1000.0, seed=0
    )
    torch.manual_seed(0)
    model = build_model(cfg, 27).to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, fused=True)
    x = torch.from_numpy(bundle.x)
    scaler = torch.amp.GradScaler("cuda", enabled=False)
    with torch.enable_grad():
        for e in range(epochs):
            train_epoch(model, opt, scaler, bundle, x, cfg, e, CPU, "bf16")
    precise_bn(model, bundle, x, cfg, epochs, CPU)
    model.eval()
    idx = random_selection(bundle.pools["test"], 1, np.random.default_rng(0))
    labels = torch.from_numpy(bundle.y[idx[:, 0]])
    xb = x[torch.from_numpy(idx)]
    preds = {}
    for p in ("fp32", "bf16"):
        with autocast(CPU, p):
            preds[p] = model(xb).float().argmax(1)
    return {
        "samples": len(labels),
        "agree": float((preds["fp32"] == preds["bf16"]).float().mean()),
        **{f"top1_{p}": float((v == labels).float().mean()) for p, v in preds.items()},
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--cache", default=".tactile_tune")
    a = ap.parse_args()
    torch.set_num_threads(1)
    ceiling = {p: matmul_rate(dtype=d) for p, d in (("fp32", torch.float32), ("bf16", torch.bfloat16))}
    print(
        f"matmul 2048^2, 1 thread: fp32 {ceiling['fp32'] / 1e9:.1f} GFLOP/s, bf16 "
        f"{ceiling['bf16'] / 1e9:.1f} GFLOP/s ({ceiling['bf16'] / ceiling['fp32']:.2f}x)"
    )
    measure("matmul 2048^2, 1 thread: bf16 / fp32", ceiling["bf16"] / ceiling["fp32"], "x")
    if not native_bf16(CPU):  # auto trains in fp32 here; a bf16 step emulated takes minutes
        print("bf16 is emulated on this CPU (no AVX512-BF16, no AMX tiles): the steps and scoring are not compared")
        verdict()
        return
    print(
        "| network | N | fp32 samples/s | bf16 samples/s | bf16 / fp32 | fp32 of ceiling | "
        "bf16 of ceiling | scoring fp32 /s | scoring bf16 /s |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for arch, n in CASES:
        rate, frac, score = {}, {}, {}
        for p in ("fp32", "bf16"):
            rate[p], flops = step_rate(arch, n, p, a.batch, a.seconds)
            frac[p] = rate[p] * flops / ceiling[p]
            score[p] = score_rate(arch, n, p, a.seconds)
        print(
            f"| {arch} | {n} | {rate['fp32']:.0f} | {rate['bf16']:.0f} | {rate['bf16'] / rate['fp32']:.2f}x | "
            f"{frac['fp32']:.2f} | {frac['bf16']:.2f} | {score['fp32']:.0f} | {score['bf16']:.0f} |",
            flush=True,
        )
        measure(f"{arch} N={n} training step: bf16 / fp32 samples/s", rate["bf16"] / rate["fp32"], "x")
    f = faithfulness(a.epochs, Path(a.cache))
    print(
        f"bf16 scoring of a ResNet10-v1 trained {a.epochs} epochs: test top-1 fp32 {100 * f['top1_fp32']:.2f}%, "
        f"bf16 {100 * f['top1_bf16']:.2f}%, predictions agree on {100 * f['agree']:.2f}% of "
        f"{f['samples']} test samples"
    )
    measure(
        f"ResNet10-v1 after {a.epochs} epochs: test predictions bf16 and fp32 scoring agree on", 100 * f["agree"], "%"
    )
    verdict()


if __name__ == "__main__":
    main()
