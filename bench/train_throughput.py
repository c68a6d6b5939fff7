"""Training throughput of the glove trainable against a bare PyTorch loop.

Both sides train the same model (ResNet10-v1 by default), batch size and
thread count, in the same process, alternating rounds so that machine noise
hits both alike.  The trainable side is the real ``train_epoch`` (frame
selection, indexing, noise augmentation, loss bookkeeping); the bare side is
``for xb, yb in batches: loss = ce(model(xb), yb); backward; step`` over
pre-built tensors.  Both run in the same precision (``--precision fp32|bf16``:
bf16 is the trainable's autocast) and memory format, with the same fused Adam.

    python bench/train_throughput.py [--arch resnet10_v1] [--frames 1] [--precision bf16] [--rounds 3]

Target: trainable >= 0.95x the bare loop.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from targets import check, verdict

from tactile_tune.checkpoints import build_model
from tactile_tune.configs import GloveTrial
from tactile_tune.data.glove_synth import synthetic_dataset
from tactile_tune.glove_bundle import prepare_bundle
from tactile_tune.runtime import autocast
from tactile_tune.trainables.glove import CHANNELS_LAST_ON_CPU, train_epoch


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--arch", default="resnet10_v1")
    ap.add_argument("--frames", type=int, default=1)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--samples", type=int, default=384)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--precision", choices=("fp32", "bf16"), default="fp32")
    ap.add_argument("--cache", default=".tactile_tune")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    ds = synthetic_dataset(Path(a.cache) / "data", profile="quick")
    bundle = prepare_bundle(ds, "by_recording", {a.frames}, 0, {"val": None, "test": None}, Path(a.cache))
    x = torch.from_numpy(bundle.x)
    cfg = GloveTrial.of(
        arch=a.arch,
        lr=1e-3,
        epochs=1,
        batch_size=a.batch,
        dropout=0.4,
        n_frames=a.frames,
        lr_period=1000.0,
        seed=0,
        samples_per_epoch=a.samples,
    )
    n = min(a.samples, len(bundle.pools["train"].anchors))
    bare_x = torch.rand(n, a.frames, 32, 32)
    bare_y = torch.randint(0, 27, (n,))

    scaler = torch.amp.GradScaler("cuda", enabled=False)  # no loss scaling: fp32 or bf16
    cpu = torch.device("cpu")

    def trainable_round(model, opt, epoch):
        train_epoch(model, opt, scaler, bundle, x, cfg, epoch, cpu, a.precision)

    def bare_round(model, opt, epoch):
        model.train()
        for b in range(0, n, a.batch):
            with autocast(cpu, a.precision):
                loss = F.cross_entropy(model(bare_x[b : b + a.batch]).float(), bare_y[b : b + a.batch])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()

    times = {"trainable": [], "bare": []}
    models = {}
    for side in times:
        torch.manual_seed(0)
        m = build_model(cfg, 27)
        if a.arch in CHANNELS_LAST_ON_CPU.get(a.precision, ()):
            m = m.to(memory_format=torch.channels_last)
        models[side] = (m, torch.optim.Adam(m.parameters(), lr=1e-3, fused=True))
    for r in range(a.rounds + 1):  # round 0 warms both up and is not counted
        for side, fn in (("trainable", trainable_round), ("bare", bare_round)):
            t = time.perf_counter()
            fn(*models[side], r)
            if r:
                times[side].append(time.perf_counter() - t)
    sps = {k: n / np.median(v) for k, v in times.items()}
    ratio = sps["trainable"] / sps["bare"]
    print(
        f"{a.arch} N={a.frames} batch={a.batch} threads={a.threads} {a.precision}: trainable {sps['trainable']:.1f} "
        f"samples/s, bare loop {sps['bare']:.1f} samples/s, ratio {ratio:.3f}"
    )
    check("trainable / bare loop samples/s", ratio, ">=", 0.95)
    verdict()


if __name__ == "__main__":
    main()
