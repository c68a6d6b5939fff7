"""Class-mean baselines in the knowledge feature space (beside 1-NN, the strong simple ones).

Neither is in the n-shot paper; both are the usual few-shot baselines of
easyfsl and work on the same frozen features u = phi(x) as NN.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from tactile_tune.methods.base import FewShotMethod
from tactile_tune.methods.registry import register_method


def class_means(features: Tensor, labels: Tensor, n_way: int) -> Tensor:
    """Prototypes of shape (n_way, F) from features (n, F) and labels (n,)."""
    return torch.stack([features[labels == c].mean(dim=0) for c in range(n_way)])


@register_method
class ProtoNet(FewShotMethod):
    """Prototypical classification: the nearest class mean, squared Euclidean distance.

    Snell, Swersky & Zemel, "Prototypical networks for few-shot learning"
    (NeurIPS 2017), here without episodic training: the prototypes live in the
    knowledge-trained feature space.  Scores are ``-||u - p_c||^2``, shape (n_query, n_way).
    """

    name = "ProtoNet"

    def fit(self, support_x: Tensor, support_y: Tensor) -> None:
        n_way, _ = self._check_support(support_x, support_y)
        u = self._embed(support_x)
        self._protos = class_means(u, support_y.to(u.device), n_way)

    def predict(self, query_x: Tensor) -> Tensor:
        return -(torch.cdist(self._embed(query_x), self._protos) ** 2)


@register_method
class SimpleShot(FewShotMethod):
    """SimpleShot (CL2N): centre by the knowledge mean feature, L2-normalise, nearest class mean.

    Wang, Chao, Weinberger & van der Maaten, "SimpleShot: revisiting
    nearest-neighbor classification for few-shot learning" (2019).  Scores
    are ``-||z - p_c||``, shape (n_query, n_way).
    """

    name = "SimpleShot"

    def _normalise(self, u: Tensor) -> Tensor:
        key = ("SimpleShot-mean",)
        cache = self.knowledge.cache
        if key not in cache:
            cache[key] = self._embed(self.knowledge.knowledge_x).mean(dim=0)
        return F.normalize(u - cache[key], dim=1)

    def fit(self, support_x: Tensor, support_y: Tensor) -> None:
        n_way, _ = self._check_support(support_x, support_y)
        z = self._normalise(self._embed(support_x))
        self._protos = class_means(z, support_y.to(z.device), n_way)

    def predict(self, query_x: Tensor) -> Tensor:
        return -torch.cdist(self._normalise(self._embed(query_x)), self._protos)
