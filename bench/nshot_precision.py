"""TactNet-II's loops in fp32 and under bf16 autocast: is bf16 faster for the nshot trainables?

On split 0's knowledge set of the quick profile, one thread, the same seed,
alternating rounds so machine noise hits both alike, this times one epoch of
each loop the nshot trainable runs: the knowledge training (``train_knowledge``,
batch 64), the Siamese twin's (``train_siamese``, 2,000 pairs an epoch), and
NK's training from scratch on a 5-way support set (``train_knowledge`` on 25
samples, many epochs), each in fp32 and in bf16.  Scoring (the frozen
features, ``embed_frozen``) is timed too.

    python bench/nshot_precision.py [--rounds 3]

Reports samples/s for each loop and precision, and bf16 / fp32.  There is no
target: the nshot trainables use bf16 only where this ratio is above 1.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from tactnet_throughput import quick_knowledge
from targets import measure, verdict

from tactile_tune.methods.base import embed_frozen
from tactile_tune.methods.knowledge import train_knowledge, train_siamese
from tactile_tune.runtime import autocast, native_bf16


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--cache", default=".tactile_tune")
    a = ap.parse_args()
    torch.set_num_threads(1)
    if not native_bf16(torch.device("cpu")):  # auto trains nshot in fp32 here; emulated bf16 is slow
        print("bf16 is emulated on this CPU (no AVX512-BF16, no AMX tiles): nothing to compare")
        verdict()
        return
    cfg, know, kx, ky = quick_knowledge(a.cache)
    n, cpu = kx.shape[0], torch.device("cpu")
    pairs = 2000
    nk_x, nk_y = kx[:25], torch.arange(5).repeat_interleave(5)

    def epoch_of(run) -> float:
        ends: list[float] = []
        run(lambda e, loss: ends.append(time.perf_counter()))
        return ends[-1] - ends[-2]

    loops = {
        "knowledge": (
            n,
            lambda p, cb: train_knowledge(
                kx,
                ky,
                len(know),
                2,
                cfg["knowledge_lr"],
                cfg["l2"],
                0,
                batch_size=64,
                feature_dim=cfg["feature_dim"],
                on_epoch=cb,
                precision=p,
            ),
        ),
        "siamese": (
            2 * pairs,
            lambda p, cb: train_siamese(
                kx, ky, 2, pairs, cfg["margin"], 0, feature_dim=cfg["feature_dim"], on_epoch=cb, precision=p
            ),
        ),
        "nk (25 samples)": (
            25,
            lambda p, cb: train_knowledge(
                nk_x,
                nk_y,
                5,
                2,
                1e-3,
                cfg["l2"],
                0,
                batch_size=25,
                feature_dim=cfg["feature_dim"],
                on_epoch=cb,
                precision=p,
            ),
        ),
    }
    net = train_knowledge(kx[:64], ky[:64], len(know), 1, 1e-3, 0.0, 0, feature_dim=cfg["feature_dim"])
    times = {(name, p): [] for name in [*loops, "scoring"] for p in ("fp32", "bf16")}
    for r in range(a.rounds + 1):  # round 0 warms up and is not counted
        for name, (_, run) in loops.items():
            for p in ("fp32", "bf16"):
                s = epoch_of(lambda cb, run=run, p=p: run(p, cb))
                if r:
                    times[name, p].append(s)
        for p in ("fp32", "bf16"):
            t = time.perf_counter()
            with autocast(cpu, p):
                embed_frozen(net, kx, "u", cpu)
            if r:
                times["scoring", p].append(time.perf_counter() - t)
    sizes = {**{k: v[0] for k, v in loops.items()}, "scoring": n}
    print("| loop | samples | fp32 /s | bf16 /s | bf16 / fp32 |")
    print("|---|---|---|---|---|")
    for name, size in sizes.items():
        fp32, bf16 = (size / float(np.median(times[name, p])) for p in ("fp32", "bf16"))
        print(f"| {name} | {size} | {fp32:.0f} | {bf16:.0f} | {bf16 / fp32:.2f}x |")
        measure(f"TactNet-II {name}: bf16 / fp32 samples/s", bf16 / fp32, "x")
    verdict()


if __name__ == "__main__":
    main()
