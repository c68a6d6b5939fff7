"""A training step against the hardware: achieved FLOP/s over this CPU's matmul rate.

In one process, on one thread (a trial's setting on this machine):

1. the FLOP rate of a large float32 matrix product (2048 x 2048), the
   practical ceiling of this CPU for dense arithmetic;
2. for ResNet10-v1, ResNet18, ResNet50 (N = 1 and 7) and TactNet-II: the FLOPs
   of one training step (forward + backward, counted by
   ``torch.utils.flop_counter.FlopCounterMode``), its samples per second in a
   bare loop (forward, backward, Adam step), and the achieved FLOP/s as a
   fraction of the matmul rate;
3. the same step in ``channels_last`` memory format, and compiled with
   ``torch.compile`` (ResNet10-v1 and TactNet-II only: compiling the larger
   nets takes minutes on 2 cores);
4. two trials with one thread each against one trial with two threads
   (aggregate samples/s of ResNet10-v1, N = 1), in separate processes.

Frames are already batched: the ResNets run all B x N frames of a batch through
the trunk as one batch (``models/resnet.py``).

    python bench/step_flops.py [--batch 32] [--seconds 3] [--no-compile]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import time

import torch
import torch.nn.functional as F
from targets import measure, verdict
from torch.utils.flop_counter import FlopCounterMode

from tactile_tune.models.registry import create_model

CASES = [
    ("resnet10_v1", 1),
    ("resnet10_v1", 7),
    ("resnet18", 1),
    ("resnet18", 7),
    ("resnet50", 1),
    ("resnet50", 7),
    ("tactnet2", 1),
]


def matmul_rate(n: int = 2048, seconds: float = 2.0, dtype: torch.dtype = torch.float32) -> float:
    """FLOP/s of an n x n matrix product in ``dtype`` on this thread."""
    a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    a @ b
    reps, t = 0, time.perf_counter()
    while time.perf_counter() - t < seconds:
        a @ b
        reps += 1
    return 2 * n**3 * reps / (time.perf_counter() - t)


def _inputs(arch: str, n: int, batch: int):
    if arch == "tactnet2":
        return create_model(arch, n_classes=30), torch.randn(batch, 1000, 4, 4), torch.randint(0, 30, (batch,))
    model = create_model(arch, n_classes=27, n_frames=n, dropout=0.4)
    return model, torch.rand(batch, n, 32, 32), torch.randint(0, 27, (batch,))


def step_flops(model, x, y) -> int:
    with FlopCounterMode(display=False) as fc:
        F.cross_entropy(model(x), y).backward()
    model.zero_grad(set_to_none=True)
    return fc.get_total_flops()


def samples_per_s(model, x, y, seconds: float) -> float:
    model.train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)

    def step():
        loss = F.cross_entropy(model(x), y)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    step()
    step()  # warm-up (a compiled model compiles here)
    steps, t = 0, time.perf_counter()
    while steps < 2 or time.perf_counter() - t < seconds:
        step()
        steps += 1
    return steps * len(x) / (time.perf_counter() - t)


def _worker(threads: int, batch: int, seconds: float, start, out) -> None:
    torch.set_num_threads(threads)
    model, x, y = _inputs("resnet10_v1", 1, batch)
    start.wait()
    out.put(samples_per_s(model, x, y, seconds))


def threads_split(batch: int, seconds: float) -> tuple[float, float]:
    """Aggregate samples/s: 2 processes x 1 thread, and 1 process x 2 threads."""
    ctx = mp.get_context("spawn")
    result = []
    for procs, threads in ((2, 1), (1, 2)):
        start, out = ctx.Barrier(procs + 1), ctx.Queue()
        ps = [ctx.Process(target=_worker, args=(threads, batch, seconds, start, out)) for _ in range(procs)]
        for p in ps:
            p.start()
        start.wait()
        result.append(sum(out.get() for _ in ps))
        for p in ps:
            p.join()
    return result[0], result[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--no-compile", action="store_true")
    a = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    peak = matmul_rate()
    print(f"matmul 2048^2 float32, 1 thread: {peak / 1e9:.1f} GFLOP/s (the ceiling below)")
    measure("matmul 2048^2 fp32, 1 thread", peak / 1e9, "GFLOP/s")
    print(
        "| model | N | GFLOP per step | samples/s | achieved GFLOP/s | fraction of matmul | "
        "channels_last / default | compiled / default |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for arch, n in CASES:
        model, x, y = _inputs(arch, n, a.batch)
        flops = step_flops(model, x, y)
        base = samples_per_s(model, x, y, a.seconds)
        rate = flops / a.batch * base
        cl = ""
        if arch != "tactnet2":  # TactNet-II has 1-d convolutions: no channels_last
            m2, _, _ = _inputs(arch, n, a.batch)
            m2.load_state_dict(model.state_dict())
            cl = f"{samples_per_s(m2.to(memory_format=torch.channels_last), x, y, a.seconds) / base:.2f}x"
        comp = ""
        if not a.no_compile and arch in ("resnet10_v1", "tactnet2") and n == 1:
            m3, _, _ = _inputs(arch, n, a.batch)
            comp = f"{samples_per_s(torch.compile(m3), x, y, a.seconds) / base:.2f}x"
        measure(f"{arch}{f' N={n}' if arch != 'tactnet2' else ''} training step: of the matmul rate", rate / peak, "")
        print(
            f"| {arch} | {n if arch != 'tactnet2' else '-'} | {flops / 1e9:.2f} | {base:.1f} | "
            f"{rate / 1e9:.1f} | {rate / peak:.2f} | {cl} | {comp} |",
            flush=True,
        )
    two_by_one, one_by_two = threads_split(a.batch, a.seconds)
    print(
        f"resnet10_v1 N=1, aggregate: 2 trials x 1 thread {two_by_one:.1f} samples/s, "
        f"1 trial x 2 threads {one_by_two:.1f} samples/s ({two_by_one / one_by_two:.2f}x)"
    )
    measure("resnet10_v1 N=1: 2 trials x 1 thread / 1 trial x 2 threads", two_by_one / one_by_two, "x")
    verdict()


if __name__ == "__main__":
    main()
