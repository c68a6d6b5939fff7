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
iterations, so it is deterministic.  OL-FCL is not convex; it runs full-batch
Adam until its support loss stops falling, under a cap (:class:`OutputLayerFCL`).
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


# OL-FCL's stopping rule (see :class:`OutputLayerFCL`).
FCL_CHECK_EVERY = 10  # Adam steps between two evaluations of the full-batch support loss
FCL_WINDOW = 500  # steps over which the best of those losses must still improve ...
FCL_RTOL = 1e-3  # ... by at least this fraction, or training stops
FCL_CAP_FACTOR = 200  # the default cap on steps, in units of ``knowledge.epochs_finetune``


def fcl_objective(fcl: nn.Module, ol: nn.Module, h: Tensor, y: Tensor, l2: float) -> float:
    """The objective OL-FCL's Adam minimises, without dropout: mean cross-entropy + (l2/2) ||theta||^2.

    Adam's ``weight_decay = l2`` adds ``l2 * theta`` to every gradient, which is the gradient
    of (l2/2) ||theta||^2 over all retrained parameters (weights and biases).  The penalty is
    part of the monitored loss because without it the cross-entropy on a separable support set
    keeps falling by a steady fraction per step, and a relative tolerance would never be met.
    """
    with torch.no_grad():
        ce = F.cross_entropy(ol(fcl(h)), y)
        penalty = sum(p.square().sum() for p in (*fcl.parameters(), *ol.parameters()))
        return float(ce + 0.5 * l2 * penalty)


@register_method
class OutputLayerFCL(FewShotMethod):
    """OL-FCL: retrain the FCL and a new output layer; the CNN features stay frozen.

    Bäuml & Tulbure (seed 001), Sec. III-A ("FCL-OL").  Full-batch Adam on the
    support set at learning rate ``lr`` (default 1e-3), with the knowledge
    training's L2 as weight decay, from a copy of the knowledge FCL and a new,
    seeded output layer.

    Trained to the end, not for a budget: every
    ``FCL_CHECK_EVERY`` = 10 steps the full-batch support objective
    (:func:`fcl_objective`, no dropout) is evaluated, and training stops at the
    first check where the best value so far is less than ``FCL_RTOL`` = 0.1%
    below the best of ``FCL_WINDOW`` = 500 steps earlier.  A window, not the
    last check: with dropout in training the objective rises at up to a third
    of the checks while it still falls on average, so a one-check rule (tried:
    1e-4 over 10 steps) stopped on noise after 280-2,000 steps, at 2-4x the
    loss it reaches later.  The window must also span the loss's plateaus:
    over 100 or 200 steps the rule stopped on them at up to 2x the final loss.
    ``steps`` caps the number of steps, so that no fit runs on; by default the
    cap is ``FCL_CAP_FACTOR`` = 200 times ``knowledge.epochs_finetune`` (20,000
    in quick, 40,000 in paper, 4,000 in smoke), above the 3,180-10,430 steps
    the rule took on quick-sized episodes (none reached the cap).  A given ``steps`` is the cap.  The
    measurement is in docs/protocol_nshot.md ("OL-FCL's stopping rule").

    Dropout (our reading of the paper): the paper retrains "the FCL and OL" of the
    same network, and TactNet-II was trained with dropout before the FCL, so
    while OL-FCL trains the pooled features pass through a copy of the knowledge
    net's dropout module in train mode, as in the knowledge training; the
    convergence checks and :meth:`predict` use none.  The dropout masks come from
    the method's seed, so a fit is deterministic given it.

    After :meth:`fit`: ``final_loss`` (the objective at the last check),
    ``steps_taken``, ``capped`` (True when the cap stopped it, not the
    tolerance) and ``loss_log`` ((step, objective) at step 0 and every check).
    """

    name = "OL-FCL"
    hparam_names = ("steps", "lr")
    # ``steps`` is a safety cap on a fit that stops at its loss plateau, not a budget to tune:
    # searched over the usual step range it would stop every fit at 25 to 400 steps.
    unsearched = ("steps",)

    def fit(self, support_x: Tensor, support_y: Tensor) -> None:
        n_way, _ = self._check_support(support_x, support_y)
        h = self._embed(support_x, part="h")  # pooled CNN features, (n_support, pooled_dim)
        y = support_y.to(h.device)
        l2 = self.knowledge.l2_default
        cap = int(self.hparams.get("steps", FCL_CAP_FACTOR * self.knowledge.epochs_finetune))
        with seeded(self.seed):
            self.dropout = copy.deepcopy(self.knowledge.model.dropout).to(h.device).train()
            self.fcl = copy.deepcopy(self.knowledge.model.fcl).to(h.device).train()
            self.ol = nn.Linear(self.fcl[0].out_features, n_way).to(h.device)
            params = [*self.fcl.parameters(), *self.ol.parameters()]
            opt = torch.optim.Adam(params, lr=float(self.hparams.get("lr", 1e-3)), weight_decay=l2)
            self.loss_log = [(0, fcl_objective(self.fcl, self.ol, h, y, l2))]
            best = [self.loss_log[0][1]]  # the best objective so far, at each check
            back = FCL_WINDOW // FCL_CHECK_EVERY  # checks per window
            step, converged = 0, False
            while step < cap and not converged:
                loss = F.cross_entropy(self.ol(self.fcl(self.dropout(h))), y)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                step += 1
                if step % FCL_CHECK_EVERY == 0 or step == cap:
                    now = fcl_objective(self.fcl, self.ol, h, y, l2)
                    self.loss_log.append((step, now))
                    best.append(min(best[-1], now))
                    if step % FCL_CHECK_EVERY == 0 and len(best) > back:
                        converged = best[-1 - back] - best[-1] < FCL_RTOL * best[-1 - back]
        self.fcl.eval()
        self.dropout.eval()
        self.steps_taken = step
        self.final_loss = self.loss_log[-1][1]
        self.capped = not converged

    @torch.no_grad()
    def predict(self, query_x: Tensor) -> Tensor:
        """Logits of the retrained FCL and OL on the frozen features, without dropout."""
        return self.ol(self.fcl(self._embed(query_x, part="h")))
