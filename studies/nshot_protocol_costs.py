"""What the 2026-12-17 protocol changes cost on one split of the quick profile, and what NK gains.

Question: what do the searched L2 and NK's new search cost on a quick split, and what does NK gain?

Answer (2026-12-17, one thread, a heavily loaded machine, so ratios only): the L2 search costs
0.79x the knowledge training.  NK's new search reaches 40.7% at n = 1 (old 35.9%) for about 2x
the seconds and 74.8% at n = 5 (old 62.6%), but at n = 10 stays at 65.0%, 21 points under the
4x-steps reference's 85.8%; so the step floors were measured next and raised to 160 (quick) and
800 (paper) (docs/benchmarks.md).

Two parts, one process, one thread, measured in the same run so the ratios hold on a busy machine:

* OL's default L2 searched on the knowledge set (``methods.knowledge.search_l2`` over the
  profile's ``l2_grid`` for ``l2_epochs``) against the knowledge training alone;
* NK's search: the old one (lr 1e-3/1e-2 x nk_epochs/2, nk_epochs epochs, 2 knowledge episodes
  of 10 queries a class) against the new (``methods.scratch``: lr 1e-3/3e-3/1e-2 at
  ``steps_for``'s step budget, 1 episode of up to 30 queries a class), and a generous
  from-scratch reference (the new search's lr, 4x its steps), each scored on the split's
  task classes over the same R draws the trainable uses.  Seconds include the search.

    python studies/nshot_protocol_costs.py [--shots 1,5,10] [--runs 2] [--split 0]
"""

from __future__ import annotations

import argparse
import itertools
import time
from pathlib import Path

import numpy as np
import torch

from tactile_tune.data.materials_synth import synthetic_materials
from tactile_tune.methods.base import KnowledgeContext
from tactile_tune.methods.knowledge import search_l2, train_knowledge
from tactile_tune.methods.registry import create_method
from tactile_tune.methods.scratch import epochs_for, knowledge_episode, steps_for
from tactile_tune.models.tactnet import tactnet2
from tactile_tune.search_spaces.nshot import DEFAULTS, PROFILES
from tactile_tune.trainables.nshot import class_rows, run_draws, support_query
from tactile_tune.trials import draw_split


def old_search(k: KnowledgeContext, n_way: int, n_shot: int) -> dict:
    """The NK search before 2026-12-17, as it was (2 x 2 grid in epochs, 2 episodes of 10 queries)."""
    gen = torch.Generator().manual_seed(k.seed * 1009 + n_shot)
    episodes = []
    for _ in range(2):
        s_idx, s_y, q_idx, q_y = knowledge_episode(k.knowledge_y, n_way, n_shot, gen)
        keep = torch.cat([torch.nonzero(q_y == c).flatten()[:10] for c in range(n_way)])
        episodes.append((s_idx, s_y, q_idx[keep], q_y[keep]))
    grid = itertools.product((1e-3, 1e-2), sorted({max(1, k.nk_epochs // 2), k.nk_epochs}))
    best, best_acc = None, -1.0
    for lr, epochs in grid:
        accs = []
        for e, (s_idx, s_y, q_idx, q_y) in enumerate(episodes):
            net = train_knowledge(k.knowledge_x[s_idx], s_y, n_way, epochs, lr, k.l2_default, k.seed + e, batch_size=16)
            with torch.no_grad():
                accs.append(float((net(k.knowledge_x[q_idx]).argmax(1) == q_y).float().mean()))
        if np.mean(accs) > best_acc:
            best, best_acc = {"lr": lr, "epochs": epochs}, float(np.mean(accs))
    return best


def accuracy(net, qx, qy) -> float:
    with torch.no_grad():
        pred = torch.cat([net(qx[i : i + 256]).argmax(1) for i in range(0, len(qx), 256)])
    return float((pred == qy).float().mean())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shots", default="1,5,10")
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--split", type=int, default=0)
    ap.add_argument("--skip-l2", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    prof = PROFILES["quick"]
    ds = synthetic_materials(Path("/tmp/tactile_tune_bench"), seed=0, samples_per_class=prof.samples_per_class)
    task, know = draw_split(args.split, len(ds.classes))
    X = torch.from_numpy(ds.X)
    kx, ky = class_rows(X, ds.y, np.array(know))
    ky = torch.from_numpy(ky)
    tx, ty = class_rows(X, ds.y, np.array(task))
    lr, l2 = DEFAULTS["knowledge_lr"], DEFAULTS["l2"]

    if not args.skip_l2:
        t0 = time.perf_counter()
        train_knowledge(kx, ky, len(know), prof.knowledge_epochs, lr, l2, args.split)
        t_know = time.perf_counter() - t0
        t0 = time.perf_counter()
        best, scores = search_l2(kx, ky, len(know), prof.l2_grid, prof.l2_epochs, lr, args.split)
        t_l2 = time.perf_counter() - t0
        print(f"knowledge training ({prof.knowledge_epochs} epochs): {t_know:.1f} s")
        print(f"l2 search ({len(prof.l2_grid)} values x {prof.l2_epochs} epochs on 80%): {t_l2:.1f} s")
        print(f"  held-out accuracy per l2: {', '.join(f'{v:g}: {a:.3f}' for v, a in scores.items())}; chosen {best:g}")
        print(f"  l2 search / knowledge training: {t_l2 / t_know:.2f}x")

    k = KnowledgeContext(
        model=tactnet2(len(know)),
        knowledge_x=kx,
        knowledge_y=ky,
        seed=args.split,
        l2_default=l2,
        nk_epochs=prof.nk_epochs,
        nk_steps=prof.nk_steps,
    )
    draws = run_draws(ty, args.split, args.split, args.runs)
    print("| n | steps old (fit) | steps new (fit) | NK old % | NK new % | NK 4x-steps reference % | s old | s new |")
    print("|---|---|---|---|---|---|---|---|")
    for n in [int(v) for v in args.shots.split(",")]:
        acc = {"old": [], "new": [], "ref": []}
        sec = {"old": 0.0, "new": 0.0}
        steps, old_hp = {}, None
        for r, perms in enumerate(draws):
            s, sy, q, qy = (torch.from_numpy(a) for a in support_query(perms, n))
            sx, qx = tx[s], tx[q]
            t0 = time.perf_counter()
            hp = old_hp = old_hp or old_search(k, 6, n)  # memoised per n, as the trainable did
            net = train_knowledge(sx, sy, 6, hp["epochs"], hp["lr"], l2, args.split * 1000 + r, batch_size=16)
            acc["old"].append(accuracy(net, qx, qy))
            sec["old"] += time.perf_counter() - t0
            steps["old"] = hp["epochs"] * -(-len(s) // 16)
            t0 = time.perf_counter()
            m = create_method("NK", k, seed=args.split * 1000 + r)
            m.fit(sx, sy)
            acc["new"].append(accuracy(m.net, qx, qy))
            sec["new"] += time.perf_counter() - t0
            steps["new"] = m.chosen["epochs"] * -(-len(s) // min(16, len(s)))
            ref_epochs = epochs_for(len(s), 4 * steps_for(len(s), prof.nk_steps, prof.nk_epochs))
            net = train_knowledge(sx, sy, 6, ref_epochs, m.chosen["lr"], l2, args.split * 1000 + r, batch_size=16)
            acc["ref"].append(accuracy(net, qx, qy))
        print(
            f"| {n} | {steps['old']} | {steps['new']} | {100 * np.mean(acc['old']):.1f} | "
            f"{100 * np.mean(acc['new']):.1f} | {100 * np.mean(acc['ref']):.1f} | {sec['old']:.1f} | {sec['new']:.1f} |"
        )


if __name__ == "__main__":
    main()
