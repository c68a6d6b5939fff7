"""Is NK's step budget enough?  NK's accuracy at 1x, 2x, 4x and 8x a profile's budget, per n.

Issue 15 asks for a budget that lets NK reach what a from-scratch TactNet-II can reach at each
n.  For one split of the synthetic set, each run's support set is trained by the NK method
(``methods.scratch``: its learning-rate search on the knowledge classes, then ``steps_for``'s
budget), and again, at the learning rate it chose, for each multiple of that budget.  Accuracy
is on the split's task classes (every query the trainable uses), the mean over runs; the ± is
the 95% binomial half-width over the pooled queries, a lower bound on the run-to-run spread.
Seconds are the training's own, summed over runs (the search is left out: it is the same for
every multiple).

    python bench/nk_budget.py [--profile quick] [--shots 1,5,10] [--runs 2] [--split 0]
                              [--mult 1,2,4,8] [--nk-steps S] [--nk-epochs E]

``--nk-steps`` / ``--nk-epochs`` replace the profile's values, to measure a candidate budget.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import torch

from tactile_tune.data.materials import synthetic_materials
from tactile_tune.methods.base import KnowledgeContext
from tactile_tune.methods.knowledge import train_knowledge
from tactile_tune.methods.registry import create_method
from tactile_tune.methods.scratch import epochs_for, steps_for
from tactile_tune.models.tactnet import tactnet2
from tactile_tune.search_spaces.nshot import DEFAULTS, PROFILES
from tactile_tune.trainables.nshot import class_rows, run_draws, support_query
from tactile_tune.trials import draw_split


def correct(net, qx, qy) -> int:
    with torch.no_grad():
        pred = torch.cat([net(qx[i : i + 256]).argmax(1) for i in range(0, len(qx), 256)])
    return int((pred == qy).sum())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--profile", default="quick", choices=sorted(PROFILES))
    ap.add_argument("--shots", default="1,5,10")
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--split", type=int, default=0)
    ap.add_argument("--mult", default="1,2,4,8")
    ap.add_argument("--nk-steps", type=int)
    ap.add_argument("--nk-epochs", type=int)
    args = ap.parse_args()
    torch.set_num_threads(1)
    prof = PROFILES[args.profile]
    prof = dataclasses.replace(
        prof,
        nk_steps=prof.nk_steps if args.nk_steps is None else args.nk_steps,
        nk_epochs=prof.nk_epochs if args.nk_epochs is None else args.nk_epochs,
    )
    mults = [int(v) for v in args.mult.split(",")]
    ds = synthetic_materials(Path("/tmp/tactile_tune_bench"), seed=0, samples_per_class=prof.samples_per_class)
    task, know = draw_split(args.split, len(ds.classes))
    X = torch.from_numpy(ds.X)
    kx, ky = class_rows(X, ds.y, np.array(know))
    tx, ty = class_rows(X, ds.y, np.array(task))
    l2 = DEFAULTS["l2"]
    k = KnowledgeContext(
        model=tactnet2(len(know)),
        knowledge_x=kx,
        knowledge_y=torch.from_numpy(ky),
        seed=args.split,
        l2_default=l2,
        nk_epochs=prof.nk_epochs,
        nk_steps=prof.nk_steps,
    )
    draws = run_draws(ty, args.split, args.split, args.runs)
    print(
        f"profile {prof.name}: nk_steps {prof.nk_steps}, nk_epochs {prof.nk_epochs}; "
        f"split {args.split}, {args.runs} runs, {torch.get_num_threads()} thread"
    )
    print("| n | lr | " + " | ".join(f"{m}x: steps, % ± CI, s" for m in mults) + " |")
    print("|---|---|" + "---|" * len(mults))
    for n in [int(v) for v in args.shots.split(",")]:
        hits = {m: 0 for m in mults}
        secs = {m: 0.0 for m in mults}
        total, lrs, steps = 0, set(), {}
        for r, perms in enumerate(draws):
            s, sy, q, qy = (torch.from_numpy(a) for a in support_query(perms, n))
            sx, qx = tx[s], tx[q]
            lr = create_method("NK", k, seed=args.split * 1000 + r).search(6, n)["lr"]
            lrs.add(lr)
            total += len(q)
            for m in mults:
                epochs = epochs_for(len(s), m * steps_for(len(s), prof.nk_steps, prof.nk_epochs))
                steps[m] = epochs * math.ceil(len(s) / min(16, len(s)))
                t0 = time.perf_counter()
                net = train_knowledge(sx, sy, 6, epochs, lr, l2, args.split * 1000 + r, batch_size=16)
                secs[m] += time.perf_counter() - t0
                hits[m] += correct(net, qx, qy)
        cells = []
        for m in mults:
            p = hits[m] / total
            ci = 1.96 * math.sqrt(p * (1 - p) / total)
            cells.append(f"{steps[m]}, {100 * p:.1f} ± {100 * ci:.1f}, {secs[m]:.1f}")
        print(f"| {n} | {'/'.join(f'{v:g}' for v in sorted(lrs))} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
