"""NK: TactNet-II trained from scratch on the task set, without pre-knowledge.

Bäuml & Tulbure (seed 001), Sec. III-A: "the original TactNet-II is directly
trained on the task set ... We use the knowledge set only for an individual
hyperparameter search for each n".  The budget is in optimiser steps
(:func:`steps_for`): at least ``knowledge.nk_steps`` at every n and at least
``knowledge.nk_epochs`` epochs, so that n = 1 (6 samples, one batch an epoch)
is not left with a handful of steps.  The search is over the learning rate
(``LR_GRID``) at that budget (the cosine decay to 0 ends every budget
converged), scored by the mean accuracy over ``knowledge.nk_search_episodes``
n-shot episodes drawn from the knowledge classes only (never the task data), and
memoised per (n_way, n) in ``knowledge.cache``.  The step floors themselves were
chosen on knowledge episodes too (``studies/nk_budget.py``).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from tactile_tune.methods.base import FewShotMethod, KnowledgeContext
from tactile_tune.methods.knowledge import train_knowledge
from tactile_tune.methods.registry import register_method

LR_GRID = (1e-3, 3e-3, 1e-2)
BATCH_SIZE = 16
_QUERY_PER_CLASS = 30


def steps_for(n_support: int, nk_steps: int, nk_epochs: int, batch_size: int = BATCH_SIZE) -> int:
    """NK's optimiser steps on ``n_support`` samples: the step floor or ``nk_epochs`` epochs, the larger.

    ``nk_steps = 0`` (contexts built before the floor) leaves the epoch budget alone.
    """
    batches = math.ceil(n_support / max(1, min(batch_size, n_support)))
    return max(nk_steps, nk_epochs * batches)


def epochs_for(n_support: int, steps: int, batch_size: int = BATCH_SIZE) -> int:
    """The whole epochs that give at least ``steps`` steps on ``n_support`` samples."""
    batches = math.ceil(n_support / max(1, min(batch_size, n_support)))
    return max(1, math.ceil(steps / batches))


def knowledge_episode(
    y: Tensor, n_way: int, n_shot: int, gen: torch.Generator, queries: int = _QUERY_PER_CLASS
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """An n_way n_shot episode from labelled knowledge data.

    Returns:
        (support_idx, support_y, query_idx, query_y): indices into the
        knowledge set, labels relabelled to 0..n_way-1; up to ``queries`` queries per class.
    """
    n_classes = int(y.max().item()) + 1
    classes = torch.randperm(n_classes, generator=gen)[:n_way]
    s_idx, s_y, q_idx, q_y = [], [], [], []
    for new, c in enumerate(classes.tolist()):
        idx = torch.nonzero(y == c).flatten()
        idx = idx[torch.randperm(idx.numel(), generator=gen)]
        n_s = min(n_shot, idx.numel() - 1)
        n_q = min(queries, idx.numel() - n_s)
        s_idx.append(idx[:n_s])
        q_idx.append(idx[n_s : n_s + n_q])
        s_y.append(torch.full((n_s,), new))
        q_y.append(torch.full((n_q,), new))
    return torch.cat(s_idx), torch.cat(s_y), torch.cat(q_idx), torch.cat(q_y)


@register_method
class NoKnowledge(FewShotMethod):
    """NK: TactNet-II from scratch on the support set; hyperparameters searched on the knowledge set.

    Bäuml & Tulbure (seed 001), Sec. III-A, the no-pre-knowledge baseline.
    Hyperparameters ``lr`` and ``epochs`` (both given) skip the search;
    ``search_episodes`` (default the context's ``nk_search_episodes``, up to 30
    queries a class each) sets how many knowledge episodes score each learning
    rate; ``batch_size`` defaults to 16.
    """

    name = "NK"
    hparam_names = ("lr", "epochs", "search_episodes", "batch_size")

    def _train(self, x: Tensor, y: Tensor, n_way: int, lr: float, epochs: int, seed: int):
        k = self.knowledge
        bs = int(self.hparams.get("batch_size", BATCH_SIZE))
        return train_knowledge(
            x, y, n_way, epochs, lr, k.l2_default, seed, k.device, batch_size=bs, precision=k.precision
        )

    def search(self, n_way: int, n_shot: int) -> dict[str, float]:
        """The best lr for n_way n_shot at :func:`steps_for`'s budget, on knowledge episodes, memoised."""
        k: KnowledgeContext = self.knowledge
        bs = int(self.hparams.get("batch_size", BATCH_SIZE))
        epochs = epochs_for(n_way * n_shot, steps_for(n_way * n_shot, k.nk_steps, k.nk_epochs, bs), bs)
        n_episodes = int(self.hparams.get("search_episodes", k.nk_search_episodes))
        key = ("NK-hparams", n_way, n_shot, epochs, bs, n_episodes)
        if key in k.cache:
            return k.cache[key]
        gen = torch.Generator().manual_seed(k.seed * 1009 + n_shot)
        episodes = [knowledge_episode(k.knowledge_y, n_way, n_shot, gen) for _ in range(n_episodes)]
        best, best_acc = None, -1.0
        for lr in LR_GRID:
            accs = []
            for e, (s_idx, s_y, q_idx, q_y) in enumerate(episodes):
                net = self._train(k.knowledge_x[s_idx], s_y, n_way, lr, epochs, k.seed + e)
                with torch.no_grad():
                    q = k.knowledge_x[q_idx]
                    pred = torch.cat([net(q[i : i + 256].to(k.device)).argmax(1).cpu() for i in range(0, len(q), 256)])
                accs.append(float((pred == q_y).float().mean()))
            acc = sum(accs) / len(accs)
            if acc > best_acc:  # ties keep the earlier (smaller) setting
                best, best_acc = {"lr": lr, "epochs": epochs, "search_accuracy": acc}, acc
        k.cache[key] = best
        return best

    def fit(self, support_x: Tensor, support_y: Tensor) -> None:
        n_way, n_shot = self._check_support(support_x, support_y)
        if "lr" in self.hparams and "epochs" in self.hparams:
            hp = {"lr": float(self.hparams["lr"]), "epochs": int(self.hparams["epochs"])}
        else:
            hp = self.search(n_way, n_shot)
        self.chosen = hp
        self.net = self._train(support_x, support_y, n_way, hp["lr"], int(hp["epochs"]), self.seed)

    @torch.no_grad()
    def predict(self, query_x: Tensor) -> Tensor:
        out = [self.net(query_x[i : i + 256].to(self.knowledge.device)) for i in range(0, query_x.shape[0], 256)]
        return torch.cat(out)
