"""Is NK's step budget enough?  NK's accuracy at 1x, 2x, 4x and 8x a profile's budget, per n,
on the knowledge classes only.

Question: is NK's step floor (``nk_steps``) long enough, judged on knowledge classes only?

Answer (2026-12-25, 2-core AMD EPYC, avx512_bf16, no AMX, fp32): not quick's 160 at n = 5, where
1280 steps gain +4.3 [+0.7, +7.9] and +4.2 [+0.8, +7.6] points on splits 0 and 1; n = 1 gains
nothing.  The paper's 800 holds on split 0 (1600 steps: +0.0, +1.3, +0.6 at n = 1, 5, 10, none
resolved).  Kept: quick 160 as a cost choice, its NK a lower bound at n = 5, and paper 800
(``nk_steps``, search_spaces/nshot.py; table in docs/benchmarks.md).

NK's floors (``nk_steps``) must be chosen without the classes the protocol tests on, as its
learning rate is.  For one split of the synthetic set, NK's learning-rate search
(``methods.scratch``: ``nk_search_episodes`` knowledge episodes at the profile's budget) picks
the rate; then ``--episodes`` other 6-way n-shot episodes, drawn from the same split's
knowledge classes with a different seed, each every remaining sample of its classes as
queries, are trained at that rate at each multiple of the budget.  The first multiple's cell is
the mean accuracy over the episodes with its Student t 95% half-width; each other multiple's is
its mean and its gain over the first, paired by episode (same support set, same seed), with
the gain's Student t 95% interval.  No task-class sample is read.

    python studies/nk_budget.py [--profile quick] [--shots 1,5,10] [--episodes 5] [--split 0]
                              [--mult 1,2,4,8] [--nk-steps S] [--nk-epochs E]

``--nk-steps`` / ``--nk-epochs`` replace the profile's values, to measure a candidate budget.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import torch

from tactile_tune.data.materials_synth import synthetic_materials
from tactile_tune.methods.base import KnowledgeContext
from tactile_tune.methods.knowledge import train_knowledge
from tactile_tune.methods.registry import create_method
from tactile_tune.methods.scratch import epochs_for, knowledge_episode, steps_for
from tactile_tune.models.tactnet import tactnet2
from tactile_tune.reports.stats import summarize
from tactile_tune.search_spaces.nshot import DEFAULTS, PROFILES
from tactile_tune.trainables.nshot import class_rows
from tactile_tune.trials import draw_split

EVAL_SEED = 7919  # the evaluation episodes' draw, apart from the search's (seed * 1009 + n)


def accuracy(net, qx, qy) -> float:
    with torch.no_grad():
        pred = torch.cat([net(qx[i : i + 256]).argmax(1) for i in range(0, len(qx), 256)])
    return float((pred == qy).float().mean())


def interval(values: np.ndarray) -> tuple[float, float]:
    """Mean and Student t 95% half-width, in points."""
    s = summarize(100 * np.asarray(values))
    return s["mean"], s["ci95"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--profile", default="quick", choices=sorted(PROFILES))
    ap.add_argument("--shots", default="1,5,10")
    ap.add_argument("--episodes", type=int, default=5)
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
    _, know = draw_split(args.split, len(ds.classes))
    kx, ky = class_rows(torch.from_numpy(ds.X), ds.y, np.array(know))
    ky = torch.from_numpy(ky)
    l2 = DEFAULTS["l2"]
    k = KnowledgeContext(
        model=tactnet2(len(know)),
        knowledge_x=kx,
        knowledge_y=ky,
        seed=args.split,
        l2_default=l2,
        nk_epochs=prof.nk_epochs,
        nk_steps=prof.nk_steps,
        nk_search_episodes=prof.nk_search_episodes,
    )
    print(
        f"profile {prof.name}: nk_steps {prof.nk_steps}, nk_epochs {prof.nk_epochs}, lr searched over "
        f"{prof.nk_search_episodes} knowledge episodes; split {args.split}, {args.episodes} evaluation "
        f"episodes of its knowledge classes, {torch.get_num_threads()} thread"
    )
    head = " | ".join(f"{m}x: steps, %, gain [95% CI]" for m in mults[1:])
    print(f"| n | lr (search acc) | {mults[0]}x: steps, % ± CI | {head} |")
    print("|---|---|" + "---|" * len(mults))
    for n in [int(v) for v in args.shots.split(",")]:
        chosen = create_method("NK", k, seed=args.split).search(6, n)
        gen = torch.Generator().manual_seed(EVAL_SEED * 1000 + args.split * 100 + n)
        episodes = [knowledge_episode(ky, 6, n, gen, queries=10_000) for _ in range(args.episodes)]
        acc = {m: [] for m in mults}
        steps = {}
        for e, (s_idx, s_y, q_idx, q_y) in enumerate(episodes):
            for m in mults:
                epochs = epochs_for(len(s_idx), m * steps_for(len(s_idx), prof.nk_steps, prof.nk_epochs))
                steps[m] = epochs * -(-len(s_idx) // min(16, len(s_idx)))
                net = train_knowledge(kx[s_idx], s_y, 6, epochs, chosen["lr"], l2, args.split * 1000 + e, batch_size=16)
                acc[m].append(accuracy(net, kx[q_idx], q_y))
        cells = [f"{steps[mults[0]]}: {a:.1f} ± {h:.1f}" for a, h in [interval(acc[mults[0]])]]
        for m in mults[1:]:
            gain, half = interval(np.array(acc[m]) - np.array(acc[mults[0]]))
            cells.append(
                f"{steps[m]}: {100 * np.mean(acc[m]):.1f}, {gain:+.1f} [{gain - half:+.1f}, {gain + half:+.1f}]"
            )
        lr = f"{chosen['lr']:g} ({100 * chosen['search_accuracy']:.1f})"
        print(f"| {n} | {lr} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
