"""Does a profile's knowledge-set L2 search resolve its strengths?

Question: at the paper profile's budget, does the knowledge-set L2 search pick a value that beats
the others beyond the noise of their held-out accuracies?

Answer (2026-12-17, bf16, one thread, a 2-core machine with avx512_bf16): no.  Over the five
values the held-out accuracy spans 75.0-75.8% on split 0 and 74.0-75.2% on split 1 (600 samples,
about ±3.5 points each); both splits pick 1e-3, by under a point.  The search stays OL's default
L2, but its pick is no better than any value of the grid (table in docs/benchmarks.md).

OL's default L2 is searched per split on the knowledge classes (``methods.knowledge.search_l2``:
each value of the profile's ``l2_grid`` trained for ``l2_epochs`` on the knowledge samples less
a held-out fifth of each class, scored there).  This runs that search as the trainable does and
prints each value's held-out accuracy with its 95% binomial half-width, and whether the chosen
value beats every other one beyond the two half-widths added.

    python studies/l2_search.py [--profile paper] [--split 0] [--precision fp32]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
import torch

from tactile_tune.data.materials_synth import synthetic_materials
from tactile_tune.methods.knowledge import L2_HOLDOUT, holdout_rows, search_l2
from tactile_tune.search_spaces.nshot import DEFAULTS, PROFILES
from tactile_tune.trainables.nshot import class_rows
from tactile_tune.trials import draw_split


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--profile", default="paper", choices=sorted(PROFILES))
    ap.add_argument("--split", type=int, default=0)
    ap.add_argument("--precision", default="fp32", choices=["fp32", "bf16"])
    args = ap.parse_args()
    torch.set_num_threads(1)
    prof = PROFILES[args.profile]
    ds = synthetic_materials(Path("/tmp/tactile_tune_bench"), seed=0, samples_per_class=prof.samples_per_class)
    _, know = draw_split(args.split, len(ds.classes))
    kx, ky = class_rows(torch.from_numpy(ds.X), ds.y, np.array(know))
    ky = torch.from_numpy(ky)
    held = holdout_rows(ky, L2_HOLDOUT, args.split)[1].numel()
    t0 = time.perf_counter()
    best, scores = search_l2(
        kx, ky, len(know), prof.l2_grid, prof.l2_epochs, DEFAULTS["knowledge_lr"], args.split, precision=args.precision
    )
    seconds = time.perf_counter() - t0
    print(
        f"profile {prof.name}, split {args.split}: {len(prof.l2_grid)} values x {prof.l2_epochs} epochs, "
        f"{held} held-out samples, {args.precision}, {seconds:.0f} s"
    )

    def half(p: float) -> float:
        return 1.96 * math.sqrt(p * (1 - p) / held)

    print("| l2 | held-out accuracy % | ± |")
    print("|---|---|---|")
    for v, acc in scores.items():
        print(f"| {v:g}{' (chosen)' if v == best else ''} | {100 * acc:.1f} | {100 * half(acc):.1f} |")
    resolved = all(scores[best] - a > half(scores[best]) + half(a) for v, a in scores.items() if v != best)
    print(f"chosen {best:g}: {'resolved against every other value' if resolved else 'not resolved'}")


if __name__ == "__main__":
    main()
