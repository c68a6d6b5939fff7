"""What a glove_grid profile costs: trials x epochs x measured seconds per epoch.

Measures, on this machine and one thread (a trial's setting), the training and
evaluation speed of each architecture at N = 1 and N = 7 (samples per second;
other N interpolated linearly in N, since the trunk runs all N frames), in fp32
and in bf16 autocast, then walks the real plan of a profile: for every trial,
its epochs x (its training samples / training speed + the val anchors scored every
epoch), plus, at each epoch the study reads, the val and test anchors with both
selections.  A ``--max-concurrent`` of ``cores`` trials at once divides the sum.

It prints the projection in fp32, in bf16, and in what ``auto`` trains on a CPU whose bf16
path it uses (bf16 up to ``GLOVE_BF16_MAX_EPOCHS`` a trial, fp32 beyond), and for the quick
profile too, so it can be checked
against the quick sweep's measured wall time (``docs/benchmarks.md``).

    python bench/projection.py [--profile paper] [--seconds 2]

Sizes of the paper profile: the real STAG file's balanced frames, 1,353 train
and 597 test per class, 27 classes; 1/8 of the training recordings go to
validation.  The quick profile: the quick synthetic set's 2,051 training, 298
val and 1,053 test anchors.  Batch 32 for training, 256 for evaluation.
"""

from __future__ import annotations

import argparse
import os
import time

import torch
import torch.nn.functional as F
from targets import measure, verdict

from tactile_tune.models.registry import create_model
from tactile_tune.runtime import autocast, native_bf16
from tactile_tune.search_spaces import glove_grid
from tactile_tune.trainables.glove import CHANNELS_LAST_ON_CPU, GLOVE_BF16_MAX_EPOCHS

CLASSES = 27
PAPER_TRAIN, PAPER_TEST, VAL_FRACTION = 1353 * CLASSES, 597 * CLASSES, 0.125
QUICK = {"train": 2051, "val": 298, "test": 1053}  # anchors of the quick synthetic set
CPU = torch.device("cpu")


def speeds(arch: str, n: int, batch: int, seconds: float, precision: str) -> tuple[float, float]:
    """(training, evaluation) samples per second of ``arch`` at N = n."""
    model = create_model(arch, n_classes=CLASSES, n_frames=n, dropout=0.4)
    if arch in CHANNELS_LAST_ON_CPU.get(precision, ()):  # as the trainable builds it
        model = model.to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, fused=True)
    x, y = torch.rand(batch, n, 32, 32), torch.randint(0, CLASSES, (batch,))

    def train():
        with autocast(CPU, precision):
            loss = F.cross_entropy(model(x).float(), y)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    xe = torch.rand(256, n, 32, 32)

    @torch.no_grad()
    def evaluate():
        model.eval()
        with autocast(CPU, precision):
            model(xe)
        model.train()

    return _rate(train, batch, seconds), _rate(evaluate, 256, seconds)


def _rate(fn, samples: int, seconds: float) -> float:
    fn()
    steps, t = 0, time.perf_counter()
    while steps < 2 or time.perf_counter() - t < seconds:
        fn()
        steps += 1
    return steps * samples / (time.perf_counter() - t)


def per_sample(table: dict, arch: str, n: int, which: int) -> float:
    """Seconds per sample at N = n, linear between the measured N = 1 and N = 7."""
    t1, t7 = 1 / table[(arch, 1)][which], 1 / table[(arch, 7)][which]
    return t1 + (n - 1) * (t7 - t1) / 6


def project(profile: str, tables: dict, precision: str) -> tuple[int, float]:
    """(trials, single-thread seconds) of a profile's whole grid, every trial in ``precision``,
    or for ``auto`` in what it resolves to on a bf16 path ``auto`` trains in (by its length)."""
    plan = glove_grid.plan("all", profile, {}, 1)
    if profile == "paper":
        train, val, test = PAPER_TRAIN * (1 - VAL_FRACTION), PAPER_TRAIN * VAL_FRACTION, PAPER_TEST
    else:
        train, val, test = QUICK["train"], QUICK["val"], QUICK["test"]
    total = 0.0
    for t in plan.trials:
        c = t.config
        resolved = precision
        if precision == "auto":
            resolved = "bf16" if c["epochs"] <= GLOVE_BF16_MAX_EPOCHS else "fp32"
        table = tables[resolved]
        fit, score = (per_sample(table, c["arch"], c["n_frames"], w) for w in (0, 1))
        selections = 1 if c["n_frames"] == 1 else 2  # random and cluster selection are both scored
        reads = len(set(t.read_at) | {c["epochs"]})
        total += c["epochs"] * (train * fit + val * score) + reads * (val + test) * selections * score
    return len(plan.trials), total


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--seconds", type=float, default=2.0)
    a = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cores = os.cpu_count() or 1
    profiles = tuple(dict.fromkeys(("quick", a.profile)))
    # Every network the walked plans train (the architecture study names them), none left out.
    archs = sorted({t.config["arch"] for p in profiles for t in glove_grid.plan("all", p, {}, 1).trials})
    tables = {}
    # Without a native bf16 path auto trains in fp32, and an emulated bf16 step takes minutes.
    native = native_bf16(CPU)
    if not native:
        print("bf16 is emulated on this CPU (no AVX512-BF16, no AMX tiles): fp32 only, which auto trains here")
    for precision in ("fp32", "bf16") if native else ("fp32",):
        table = tables[precision] = {}
        for arch in archs:
            for n in (1, 7):
                table[(arch, n)] = speeds(arch, n, a.batch, a.seconds, precision)
                print(
                    f"{precision} {arch} N={n}: train {table[(arch, n)][0]:.1f}, eval "
                    f"{table[(arch, n)][1]:.1f} samples/s (1 thread)",
                    flush=True,
                )
    for precision in ("fp32", "bf16", "auto") if native else ("fp32",):
        for profile in profiles:
            trials, seconds = project(profile, tables, precision)
            wall = seconds / cores
            measure(f"{profile} grid ({trials} trials), {precision}: wall on {cores} cores", wall / 60, "min")
            print(
                f"{precision} {profile}: {trials} trials, {seconds / 3600:,.1f} h of one thread; on this "
                f"{cores}-core machine with {cores} trials at once: {wall / 60:,.1f} min = "
                f"{wall / 3600:,.1f} h = {wall / 86400:,.1f} days",
                flush=True,
            )
    verdict()


if __name__ == "__main__":
    main()
