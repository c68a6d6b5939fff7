"""What a trial's own CPU and memory numbers cost it: ``ProcessUsage.since_last`` against one
training step of the cheapest glove network, in the same process.

Each round times 10 training steps of ResNet10-v1 (N = 1, batch 32, one thread, fp32) and
2,000 ``since_last()`` calls, alternating, so that machine noise hits both alike.  A trial
calls it once per epoch, and an epoch is at least two such steps plus its evaluation, so
call / step bounds its share of a trial from above.

    python bench/system_metrics.py [--rounds 5]

Target (issue 18): system metrics on by default only where they cost under 2% of a trial.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
import torch.nn.functional as F
from targets import check, verdict

from tactile_tune.models.registry import create_model
from tactile_tune.runtime import ProcessUsage

STEPS, CALLS = 10, 2000


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    model = create_model("resnet10_v1", n_frames=1, n_classes=27)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    x, y = torch.randn(32, 1, 32, 32), torch.randint(0, 27, (32,))
    usage = ProcessUsage(torch.device("cpu"))
    steps, calls = [], []
    for _ in range(args.rounds):
        t0 = time.perf_counter()
        for _ in range(STEPS):
            opt.zero_grad()
            F.cross_entropy(model(x), y).backward()
            opt.step()
        steps.append((time.perf_counter() - t0) / STEPS)
        t0 = time.perf_counter()
        for _ in range(CALLS):
            usage.since_last()
        calls.append((time.perf_counter() - t0) / CALLS)
    for i, (s, c) in enumerate(zip(steps, calls)):
        print(f"round {i}: step {1e3 * s:.1f} ms, since_last {1e6 * c:.1f} us, ratio {c / s:.2e}")
    ratio = statistics.median(c / s for s, c in zip(steps, calls))
    check("since_last / training step (median)", ratio, "<", 0.02)
    verdict()


if __name__ == "__main__":
    main()
