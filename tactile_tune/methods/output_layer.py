"""Fine-tuning methods: retrain the output layer (and optionally the FCL) on the task set.

Bäuml & Tulbure (seed 001), Sec. III-A and III-C.  The knowledge-trained
TactNet-II is copied; a new output layer for the n_way task classes is trained
on the support set while the layers below stay fixed:

- OL-FCL: the FCL and the new OL are retrained (the CNN features are frozen).
- OL: only the OL, with the default L2 strength of the knowledge training.
- OL-opt: only the OL, with the concept-learning strength s = 1/(2 sigma^2), centre 0.
- OL-mean: OL-opt with the centre at mu, the mean knowledge class weight
  vector (Bauer et al. 2017): E(W) = -log p(D|W) + s sum_c ||w_c - mu||^2.

The frozen features are computed once (and memoised); the OL fit is a convex
logistic regression, solved full-batch with L-BFGS for a fixed number of
iterations, so it is deterministic.
"""

from __future__ import annotations

import copy

import torch
import torch.nn as nn
import torch.nn.functional as F
from torch import Tensor

from tactile_tune.methods.base import FewShotMethod, seeded
from tactile_tune.methods.concept_learning import concept_penalty, ol_prior
from tactile_tune.methods.registry import register_method


def fit_output_layer(
    u: Tensor, y: Tensor, W0: Tensor, b0: Tensor, m: Tensor | float, s: float, steps: int
) -> tuple[Tensor, Tensor]:
    """Minimise ``sum_i -log p(y_i | u_i) + s * sum_c ||w_c - m||^2`` over (W, b) with L-BFGS.

    Args:
        u: support features, shape (n_support, F); y: labels (n_support,).
        W0, b0: the initial weight (n_way, F) and bias (n_way,).
        m: the centre of the penalty (shape (F,) or 0); the bias is not penalised.
        s: the penalty strength.
        steps: L-BFGS iterations.

    Returns:
        the fitted (W, b), float32.
    """
    u = u.detach().double()
    m = m.detach().double() if isinstance(m, Tensor) else float(m)
    W = W0.detach().double().clone().requires_grad_(True)
    b = b0.detach().double().clone().requires_grad_(True)
    opt = torch.optim.LBFGS(
        [W, b],
        lr=1.0,
        max_iter=steps,
        history_size=20,
        line_search_fn="strong_wolfe",
        tolerance_grad=1e-9,
        tolerance_change=1e-12,
    )

    def closure() -> Tensor:
        opt.zero_grad()
        loss = F.cross_entropy(u @ W.T + b, y, reduction="sum") + concept_penalty(W, m, s)
        loss.backward()
        return loss

    opt.step(closure)
    return W.detach().float(), b.detach().float()


class _OutputLayerMethod(FewShotMethod):
    """Retrain a new output layer on frozen knowledge features u (B, F).

    Subclasses choose the penalty (:meth:`_penalty`) and the initialisation (:meth:`_init`).
    """

    hparam_names = ("steps",)

    def _prior(self) -> tuple[Tensor, float, float]:
        key = ("ol_prior",)
        cache = self.knowledge.cache
        if key not in cache:
            cache[key] = ol_prior(self.knowledge.model.ol.weight)
        return cache[key]

    def _penalty(self, n_support: int) -> tuple[Tensor | float, float]:
        """(m, s) of the L2 term."""
        raise NotImplementedError

    def _init(self, n_way: int, dim: int) -> tuple[Tensor, Tensor]:
        """Default ``nn.Linear`` initialisation, seeded."""
        with seeded(self.seed):
            layer = nn.Linear(dim, n_way)
        return layer.weight.detach(), layer.bias.detach()

    def fit(self, support_x: Tensor, support_y: Tensor) -> None:
        n_way, _ = self._check_support(support_x, support_y)
        u = self._embed(support_x)
        W0, b0 = self._init(n_way, u.shape[1])
        m, s = self._penalty(u.shape[0])
        steps = int(self.hparams.get("steps", self.knowledge.epochs_finetune))
        self.W, self.b = fit_output_layer(u, support_y.to(u.device), W0.to(u), b0.to(u), m, s, steps)

    def predict(self, query_x: Tensor) -> Tensor:
        return self._embed(query_x) @ self.W.T + self.b


@register_method
class OutputLayer(_OutputLayerMethod):
    """OL: retrain only the output layer, with the knowledge training's default L2.

    Bäuml & Tulbure (seed 001), Sec. III-A.  The knowledge training used Adam
    with ``weight_decay = l2_default`` on the mean loss, i.e. a penalty
    (l2/2) ||W||^2 per sample; on the summed support loss that is
    s = n_support * l2_default / 2 with centre 0.
    """

    name = "OL"

    def _penalty(self, n_support: int) -> tuple[float, float]:
        return 0.0, n_support * self.knowledge.l2_default / 2.0


@register_method
class OutputLayerOpt(_OutputLayerMethod):
    """OL-opt: OL with the concept-learning strength s = 1/(2 sigma^2) and centre m = 0.

    Bäuml & Tulbure (seed 001), Sec. III-C, after Bauer et al., "Discriminative
    k-shot learning using probabilistic models" (2017).  Hyperparameter ``s``
    overrides the computed strength.
    """

    name = "OL-opt"
    hparam_names = ("steps", "s")

    def _penalty(self, n_support: int) -> tuple[float, float]:
        return 0.0, float(self.hparams.get("s", self._prior()[2]))


@register_method
class OutputLayerMean(_OutputLayerMethod):
    """OL-mean: the full concept-learning MAP estimate, centre m = mu and s = 1/(2 sigma^2).

    Bäuml & Tulbure (seed 001), Sec. III-C, after Bauer et al. (2017): every
    new class row w_c is pulled towards mu, the mean knowledge class weight
    vector; the rows start at mu and the bias at the mean knowledge bias.
    Hyperparameter ``s`` overrides the computed strength (Fig. 5's sweep).
    """

    name = "OL-mean"
    hparam_names = ("steps", "s")

    def _penalty(self, n_support: int) -> tuple[Tensor, float]:
        mu, _, s = self._prior()
        return mu, float(self.hparams.get("s", s))

    def _init(self, n_way: int, dim: int) -> tuple[Tensor, Tensor]:
        mu = self._prior()[0]
        b = self.knowledge.model.ol.bias.detach().mean()
        return mu.expand(n_way, dim).clone(), b.expand(n_way).clone()


@register_method
class OutputLayerFCL(FewShotMethod):
    """OL-FCL: retrain the FCL and a new output layer; the CNN features stay frozen.

    Bäuml & Tulbure (seed 001), Sec. III-A ("FCL-OL").  Full-batch Adam on the
    support set for ``steps`` steps (default ``knowledge.epochs_finetune``) at
    learning rate ``lr``, with the default L2 as weight decay.
    """

    name = "OL-FCL"
    hparam_names = ("steps", "lr")

    def fit(self, support_x: Tensor, support_y: Tensor) -> None:
        n_way, _ = self._check_support(support_x, support_y)
        h = self._embed(support_x, part="h")  # pooled CNN features, (n_support, pooled_dim)
        y = support_y.to(h.device)
        with seeded(self.seed):
            self.fcl = copy.deepcopy(self.knowledge.model.fcl).to(h.device).train()
            self.ol = nn.Linear(self.fcl[0].out_features, n_way).to(h.device)
            params = [*self.fcl.parameters(), *self.ol.parameters()]
            opt = torch.optim.Adam(
                params, lr=float(self.hparams.get("lr", 1e-3)), weight_decay=self.knowledge.l2_default
            )
            for _ in range(int(self.hparams.get("steps", self.knowledge.epochs_finetune))):
                loss = F.cross_entropy(self.ol(self.fcl(h)), y)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
        self.fcl.eval()

    @torch.no_grad()
    def predict(self, query_x: Tensor) -> Tensor:
        return self.ol(self.fcl(self._embed(query_x, part="h")))
