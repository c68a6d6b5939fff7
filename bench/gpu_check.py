"""The Python half of bench/gpu_check.sh: check GPU sweeps, time GPU epochs.

python bench/gpu_check.py verify mlflow.db SWEEP [SWEEP ...]
    Every child run of each sweep finished and recorded a CUDA device
    (tag tactile_tune.device = cuda:<card>); exit 1 otherwise.

python bench/gpu_check.py epochs [--archs resnet10_v1,resnet18,resnet50]
                          [--samples 36531] [--frames 7] [--batch 64] [--pack 1,4] [--amp]
    Seconds per training epoch of each model at the paper's size (36,531
    training samples of N = 7 frames, batch 64), one trial alone on the GPU
    and PACK trials sharing it (as --gpus-per-trial 1/PACK makes Ray do:
    separate processes on one card), printed as a Markdown table for
    docs/benchmarks.md.  Synthetic tensors, already on the GPU: this times
    the model's forward, backward and optimiser step, not data handling.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import sqlite3
import sys
import time


def verify(db: str, sweeps: list[str]) -> int:
    """0 when every trial of every sweep finished on CUDA, else 1 (with what was wrong)."""
    con = sqlite3.connect(db)
    bad = 0
    for sweep in sweeps:
        rows = con.execute(
            """select r.name, r.status, coalesce(d.value, '') from runs r
               join tags role on role.run_uuid = r.run_uuid and role.key = 'tactile_tune.role'
               join tags s on s.run_uuid = r.run_uuid and s.key = 'tactile_tune.sweep'
               left join tags d on d.run_uuid = r.run_uuid and d.key = 'tactile_tune.device'
               where role.value = 'trial' and s.value = ? and r.lifecycle_stage = 'active'""",
            (sweep,),
        ).fetchall()
        if not rows:
            print(f"FAIL {sweep}: no trial runs")
            bad += 1
        for name, status, device in rows:
            ok = status == "FINISHED" and device.startswith("cuda:")
            bad += not ok
            print(f"{'ok  ' if ok else 'FAIL'} {sweep} / {name}: {status} on {device or 'no device tag'}")
    return 1 if bad else 0


def _epoch(arch: str, frames: int, batch: int, samples: int, amp: bool, barrier, results) -> None:
    """One process: warm up, wait for the others, time one epoch of steps."""
    import torch
    import torch.nn.functional as F

    from tactile_tune.models.registry import create_model

    torch.backends.cudnn.benchmark = True
    model = create_model(arch, n_classes=27, n_frames=frames, dropout=0.4).cuda().train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    scaler = torch.amp.GradScaler("cuda", enabled=amp)
    x = torch.randn(batch, frames, 32, 32, device="cuda")
    y = torch.randint(0, 27, (batch,), device="cuda")

    def step():
        with torch.autocast("cuda", dtype=torch.float16, enabled=amp):
            loss = F.cross_entropy(model(x), y)
        opt.zero_grad(set_to_none=True)
        scaler.scale(loss).backward()
        scaler.step(opt)
        scaler.update()

    for _ in range(20):  # cudnn's algorithm search and the allocator settle here
        step()
    torch.cuda.synchronize()
    barrier.wait()
    t0 = time.perf_counter()
    for _ in range(math.ceil(samples / batch)):
        step()
    torch.cuda.synchronize()
    results.put(time.perf_counter() - t0)


def time_epoch(arch: str, pack: int, frames: int, batch: int, samples: int, amp: bool) -> float:
    """Wall seconds until all ``pack`` concurrent processes have trained one epoch each."""
    ctx = mp.get_context("spawn")
    barrier, results = ctx.Barrier(pack), ctx.Queue()
    procs = [
        ctx.Process(target=_epoch, args=(arch, frames, batch, samples, amp, barrier, results)) for _ in range(pack)
    ]
    for p in procs:
        p.start()
    times = [results.get(timeout=600) for _ in procs]
    for p in procs:
        p.join()
        if p.exitcode:
            raise RuntimeError(f"{arch}: a timing process exited with {p.exitcode}")
    return max(times)


def table(rows: list[tuple[str, dict[int, float]]], samples: int) -> str:
    """Markdown: seconds per epoch alone and packed, and what packing gains in throughput."""
    packs = sorted(rows[0][1])
    head = ["model"] + [f"s/epoch, {p} trial{'s' if p > 1 else ''} on the GPU" for p in packs]
    head += [f"throughput x{p} packed vs alone" for p in packs[1:]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for arch, secs in rows:
        gains = [f"{(p * samples / secs[p]) / (packs[0] * samples / secs[packs[0]]):.2f}x" for p in packs[1:]]
        lines.append("| " + " | ".join([arch] + [f"{secs[p]:.1f}" for p in packs] + gains) + " |")
    return "\n".join(lines)


def epochs(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="gpu_check.py epochs")
    ap.add_argument("--archs", default="resnet10_v1,resnet18,resnet50")
    ap.add_argument("--samples", type=int, default=36531)
    ap.add_argument("--frames", type=int, default=7)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--pack", default="1,4")
    ap.add_argument("--amp", action="store_true")
    a = ap.parse_args(argv)
    import torch

    if not torch.cuda.is_available():
        print("error: no CUDA GPU visible to torch", file=sys.stderr)
        return 2
    packs = [int(p) for p in a.pack.split(",")]
    rows = []
    for arch in a.archs.split(","):
        secs = {p: time_epoch(arch, p, a.frames, a.batch, a.samples, a.amp) for p in packs}
        rows.append((arch, secs))
        print(f"{arch}: " + ", ".join(f"{p} on the GPU {s:.1f} s" for p, s in secs.items()), flush=True)
    print(
        f"\n{torch.cuda.get_device_name()}, torch {torch.__version__}, one training epoch of "
        f"{a.samples} samples, N = {a.frames}, batch {a.batch}, {'AMP' if a.amp else 'fp32/TF32'}:\n"
    )
    print(table(rows, a.samples))
    return 0


def main() -> int:
    if len(sys.argv) < 2 or sys.argv[1] in ("-h", "--help"):
        print(__doc__)
        return 0
    if sys.argv[1] == "verify" and len(sys.argv) >= 4:
        return verify(sys.argv[2], sys.argv[3:])
    if sys.argv[1] == "epochs":
        return epochs(sys.argv[2:])
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
