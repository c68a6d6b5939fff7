"""What ``--methods all`` costs on one split, against the knowledge training alone.

One split of the quick profile, in one process, timed in parts, as the trial
runs them (in the precision it resolves to): the knowledge-set L2 search,
knowledge training, Siamese training, and the evaluation of every method x
shot x run on the shared knowledge.  Reports

* methods all / knowledge alone (target <= 1.3x), and the same over all the
  training on the knowledge set (the classification net and the Siamese twin);
* the transfer methods alone (all but NK and Siamese) over knowledge alone;
* the protocol's floor: the ratio if NK's hyperparameter search and every
  other method cost nothing, leaving only the work the protocol cannot skip:
  the Siamese training, and NK's from-scratch training and prediction per
  (n, run) with its searched hyperparameters fixed;
* the naive plan, where every method retrains its own network, against the
  shared plan: built from the same measured parts (each knowledge-based method
  pays one knowledge training, Siamese pays its own training).

    python bench/nshot_methods_all.py [--split 0] [--threads 1]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch
from targets import check, verdict

from tactile_tune.configs import NShotTrial
from tactile_tune.data.materials_synth import synthetic_materials
from tactile_tune.methods.base import KnowledgeContext
from tactile_tune.methods.knowledge import train_knowledge, train_siamese
from tactile_tune.methods.registry import method_class, method_names
from tactile_tune.runtime import resolve_precision
from tactile_tune.search_spaces.nshot import PROFILES, plan
from tactile_tune.trainables.nshot import class_rows, evaluate, knowledge_l2
from tactile_tune.trials import draw_split


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--split", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--cache", default=".tactile_tune")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    prof = PROFILES[a.profile]
    ds = synthetic_materials(Path(a.cache) / "data", samples_per_class=prof.samples_per_class)
    cfg = NShotTrial.from_wire(plan(a.profile).trials[a.split].wire())
    task, know = draw_split(a.split, len(ds.classes))
    X = torch.from_numpy(ds.X)
    kx, ky = class_rows(X, ds.y, know)
    ky = torch.from_numpy(ky)
    tx, ty = class_rows(X, ds.y, task)

    cpu = torch.device("cpu")
    precision = resolve_precision(cfg.precision, cpu)
    t = time.perf_counter()
    l2, _ = knowledge_l2(cfg, kx, ky, len(know), cpu, precision)  # the trial's search, unless --set l2
    t_l2 = time.perf_counter() - t
    t = time.perf_counter()
    model = train_knowledge(
        kx,
        ky,
        len(know),
        cfg.knowledge_epochs,
        cfg.knowledge_lr,
        l2,
        cfg.seed,
        feature_dim=cfg.feature_dim,
        precision=precision,
    )
    t_know = time.perf_counter() - t
    t = time.perf_counter()
    siamese = train_siamese(
        kx,
        ky,
        cfg.siamese_epochs,
        cfg.siamese_pairs,
        cfg.margin,
        cfg.seed,
        feature_dim=cfg.feature_dim,
        precision=precision,
    )
    t_siam = time.perf_counter() - t

    def context(model=model, siamese=siamese):
        return KnowledgeContext(
            model=model,
            knowledge_x=kx,
            knowledge_y=ky,
            siamese=siamese,
            seed=cfg.seed,
            l2_default=l2,
            epochs_finetune=cfg.finetune_steps,
            nk_epochs=cfg.nk_epochs,
        )

    per_method, nk_hparams = {}, {}
    for name in method_names():  # each alone, as the naive plan would run it: only its own nets
        ctx = (
            context(model=None, siamese=None)
            if name == "NK"
            else context(siamese=siamese if method_class(name).needs_siamese else None)
        )
        t = time.perf_counter()
        evaluate(ctx, tx, ty, cfg.but(methods=[name], s_factors=[]))
        per_method[name] = time.perf_counter() - t
        if name == "NK":
            nk_hparams = {k: v for k, v in ctx.cache.items() if k[0] == "NK-hparams"}
    # NK again with the hyperparameters its search chose already in the memo: what is left
    # is the protocol's own work, a from-scratch training and a prediction per (n, run).
    # No frozen nets, so evaluate embeds nothing that NK does not use.
    ctx = context(model=None, siamese=None)
    ctx.cache.update(nk_hparams)
    t = time.perf_counter()
    evaluate(ctx, tx, ty, cfg.but(methods=["NK"], s_factors=[]))
    t_nk_fits = time.perf_counter() - t
    t = time.perf_counter()  # all together on one shared context, as the trainable does
    evaluate(context(), tx, ty, cfg.but(methods=method_names()))
    t_eval = time.perf_counter() - t
    shared = t_l2 + t_know + t_siam + t_eval  # the trial's work on one split
    # The transfer methods alone: everything but the two baselines that train nets of their own.
    transfer = [m for m in method_names() if m != "NK" and not method_class(m).needs_siamese]
    t = time.perf_counter()
    evaluate(context(siamese=None), tx, ty, cfg.but(methods=transfer))
    t_transfer = time.perf_counter() - t
    naive = sum(
        per_method[m] + (t_siam if method_class(m).needs_siamese else (0.0 if m == "NK" else t_l2 + t_know))
        for m in per_method
    )
    print(
        f"profile {a.profile}, split {a.split}, {a.threads} thread(s), {precision}: L2 search {t_l2:.1f}s "
        f"(l2 = {l2:g}), knowledge {t_know:.1f}s, "
        f"siamese {t_siam:.1f}s, evaluation of all {len(per_method)} methods together "
        f"(with the Fig. 5 strength sweep) {t_eval:.1f}s"
    )
    for m, s in per_method.items():
        print(f"  {m:10s} alone {s:6.1f}s")
    print(
        f"  NK without its search (hyperparameters fixed) {t_nk_fits:.1f}s, "
        f"so its search {per_method['NK'] - t_nk_fits:.1f}s"
    )
    print(f"methods all / knowledge alone: {shared / t_know:.2f}x")
    print(f"methods all / all knowledge-set training (knowledge net + Siamese twin): {shared / (t_know + t_siam):.2f}x")
    print(
        f"--methods {','.join(transfer)} (no NK, no Siamese) / knowledge alone: "
        f"{(t_l2 + t_know + t_transfer) / t_know:.2f}x"
    )
    print(
        f"protocol floor / knowledge alone: {(t_know + t_siam + t_nk_fits) / t_know:.2f}x "
        f"(NK's search and every other method at zero cost)"
    )
    print(f"naive plan (a network per method) / shared plan: {naive / shared:.2f}x")
    check("methods all / knowledge alone", shared / t_know, "<=", 1.3)
    verdict()


if __name__ == "__main__":
    main()
