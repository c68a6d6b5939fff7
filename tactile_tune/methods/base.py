"""The one interface every n-shot method implements, in the style of easyfsl.

easyfsl's ``FewShotClassifier`` has ``process_support_set(support, labels)``
and ``forward(query)``; here they are :meth:`FewShotMethod.fit` and
:meth:`FewShotMethod.predict`.  Everything a split's trial computes once (the
knowledge-trained TactNet-II, the knowledge set, the Siamese net, memoised
features) travels in a :class:`KnowledgeContext` shared by all methods.
"""

from __future__ import annotations

import abc
import contextlib
import hashlib
import weakref
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, ClassVar

import torch
import torch.nn as nn
from torch import Tensor

from tactile_tune.errors import InputError

_EMBED_BATCH = 256


@dataclass
class KnowledgeContext:
    """What one split's trial computed once and every method shares.

    Attributes:
        model: TactNet-II trained on the C~ knowledge classes.  Methods must not
            mutate it; fine-tuning works on copies.
        knowledge_x: the knowledge set, shape (N~, T, 4, 4).
        knowledge_y: its labels, shape (N~,), in 0..C~-1.
        siamese: the Siamese twin network (a TactNet-II whose ``embed`` is the
            twin mapping), or None when no method needs it.
        device: where the methods compute.
        precision: what NK trains in (``fp32`` or ``bf16``); features and fine-tuning are fp32.
        seed: the trial's seed; every method is deterministic given it.
        l2_default: the weight decay of the knowledge training (OL's L2 strength).
        epochs_finetune: optimisation steps for fine-tuning the output layers.
        nk_epochs: NK's epoch floor: its from-scratch training runs at least this many epochs.
        nk_steps: NK's optimiser-step floor at every n (``methods.scratch.steps_for``); 0, as
            in contexts built before it, leaves the epoch budget alone.
        nk_search_episodes: knowledge-class episodes that score each of NK's learning rates;
            1, as in contexts built before it, is one episode.
        cache: per-trial memo (features of support/query sets, the OL prior,
            NK's hyperparameters per n); start each trial with a fresh dict.
    """

    model: nn.Module
    knowledge_x: Tensor
    knowledge_y: Tensor
    siamese: nn.Module | None = None
    device: torch.device = field(default_factory=lambda: torch.device("cpu"))
    seed: int = 0
    precision: str = "fp32"  # of NK's training from scratch: fp32 or bf16
    l2_default: float = 1e-4
    epochs_finetune: int = 100
    nk_epochs: int = 30
    nk_steps: int = 0
    nk_search_episodes: int = 1
    cache: dict = field(default_factory=dict)


class FewShotMethod(abc.ABC):
    """Base class of the n-shot methods.

    A subclass sets ``name`` (the paper's name, e.g. ``"OL-mean"``), lists
    the hyperparameters it accepts in ``hparam_names`` (``seed`` is always
    accepted), and implements :meth:`fit` and :meth:`predict`.

    Args:
        knowledge: the split's shared :class:`KnowledgeContext`.
        **hparams: method hyperparameters; an unknown one raises InputError.
    """

    name: ClassVar[str]
    needs_siamese: ClassVar[bool] = False
    hparam_names: ClassVar[tuple[str, ...]] = ()

    def __init__(self, knowledge: KnowledgeContext, **hparams: Any):
        unknown = sorted(set(hparams) - set(self.hparam_names) - {"seed"})
        if unknown:
            allowed = ", ".join(("seed", *self.hparam_names))
            raise InputError(f"method {self.name}: unknown hyperparameter(s) {', '.join(unknown)}; allowed: {allowed}")
        self.knowledge = knowledge
        self.seed = int(hparams.pop("seed", knowledge.seed))
        self.hparams = hparams
        self.n_way = 0

    @abc.abstractmethod
    def fit(self, support_x: Tensor, support_y: Tensor) -> None:
        """Learn the task from the support set.

        Args:
            support_x: shape (n_way * n_shot, T, 4, 4).
            support_y: shape (n_way * n_shot,), labels in 0..n_way-1.
        """

    @abc.abstractmethod
    def predict(self, query_x: Tensor) -> Tensor:
        """Scores of shape (n_query, n_way); the argmax is the predicted class."""

    # ------------------------------------------------------------------ helpers

    def _check_support(self, support_x: Tensor, support_y: Tensor) -> tuple[int, int]:
        """Validate a support set and return (n_way, n_shot)."""
        if support_x.shape[0] != support_y.shape[0] or support_y.ndim != 1:
            raise InputError(f"method {self.name}: support_x and support_y disagree in length")
        n_way = int(support_y.max().item()) + 1
        counts = torch.bincount(support_y, minlength=n_way)
        if int(counts.min()) < 1:
            raise InputError(f"method {self.name}: support labels must cover 0..{n_way - 1}")
        self.n_way = n_way
        return n_way, int(counts.min())

    def _embed(self, x: Tensor, part: str = "u", net: nn.Module | None = None, tag: str = "knowledge") -> Tensor:
        """Frozen features of ``x``, memoised in ``knowledge.cache``.

        ``part="u"`` gives the FCL feature u (B, F); ``part="h"`` the pooled CNN
        features before the FCL (B, pooled_dim).  ``net`` defaults to the
        knowledge model; pass another with a distinct ``tag``.
        """
        net = self.knowledge.model if net is None else net
        key = embed_key(tag, part, x)
        cache = self.knowledge.cache
        if key not in cache:
            cache[key] = embed_frozen(net, x, part, self.knowledge.device)
        return cache[key]


def embed_key(tag: str, part: str, x: Tensor) -> tuple:
    """The memo key of the frozen features of ``x`` (see :meth:`FewShotMethod._embed`)."""
    return ("embed", tag, part, tensor_digest(x))


def remember_features(knowledge: KnowledgeContext, tag: str, part: str, x: Tensor, features: Tensor) -> None:
    """Seed the memo with features computed elsewhere, e.g. rows of a whole-set embedding.

    In eval mode every sample's features are independent of its batch, so the
    rows of one embedding of the task set are the embedding of any subset.
    """
    knowledge.cache[embed_key(tag, part, x)] = features


# id(tensor) -> (weak reference, the tensor's version counter, digest).  A query set is
# tens of MB and every method's _embed asks for its key, so hashing it again each time cost
# more than most methods' own work (bench/nshot_methods_all.py, docs/benchmarks.md).
_DIGESTS: dict[int, tuple[weakref.ref, int, str]] = {}


def tensor_digest(x: Tensor) -> str:
    """A content hash of a tensor (shape, dtype and values), for memo keys.

    Hashed once per tensor object: the digest is remembered while the tensor lives
    and its version counter (bumped by every in-place change) is unchanged.  ``_version``
    is torch's own autograd counter, not public API: tests/test_library_contracts.py checks it.
    """
    hit = _DIGESTS.get(id(x))
    if hit is not None and hit[0]() is x and hit[1] == x._version:
        return hit[2]
    h = hashlib.blake2b(digest_size=12)
    h.update(repr((tuple(x.shape), str(x.dtype))).encode())
    h.update(x.detach().cpu().contiguous().numpy())  # the buffer itself, not a bytes copy
    return _remember_digest(x, h.hexdigest())


def rows_of(x: Tensor, idx: Tensor) -> Tensor:
    """``x[idx]``, keyed by x's digest and the indices instead of a hash of its values.

    A split's support and query sets are rows of the task set: hashing each
    (a query set is ~38 MB) cost more than most methods' own work.  The
    derived key names the content as exactly as a content hash does (the
    same x and indices give the same rows); the same rows reached another way
    get another key, which costs a recomputation, never a wrong answer.
    """
    if idx.dtype not in (torch.int32, torch.int64):  # bool and uint8 index as masks
        raise ValueError(f"rows_of takes integer row indices, not {idx.dtype}")
    idx = idx.detach().cpu().to(torch.int64).contiguous()
    out = x[idx]
    h = hashlib.blake2b(b"rows", digest_size=12)
    h.update(tensor_digest(x).encode())
    h.update(repr(tuple(idx.shape)).encode())  # (2,) and (1, 2) indices give other shapes
    h.update(idx.numpy())
    _remember_digest(out, h.hexdigest())
    return out


def _remember_digest(x: Tensor, digest: str) -> str:
    key = id(x)
    _DIGESTS[key] = (weakref.ref(x, lambda _ref, k=key: _forget(k, _ref)), x._version, digest)
    return digest


def _forget(key: int, ref: weakref.ref) -> None:
    hit = _DIGESTS.get(key)
    if hit is not None and hit[0] is ref:  # not an entry of a newer tensor at the same id
        del _DIGESTS[key]


@torch.no_grad()
def embed_frozen(net: nn.Module, x: Tensor, part: str, device: torch.device) -> Tensor:
    """Features of ``x`` in eval mode, in batches; returns (B, D) on ``device``.

    The net's train/eval mode is restored afterwards; its parameters are untouched.
    """
    fn = {"u": net.embed, "h": net.forward_features}[part]
    was_training = net.training
    net.eval()
    try:
        out = [fn(x[i : i + _EMBED_BATCH].to(device)) for i in range(0, x.shape[0], _EMBED_BATCH)]
    finally:
        net.train(was_training)
    return torch.cat(out)


@contextlib.contextmanager
def seeded(seed: int) -> Iterator[None]:
    """Run a block with torch's global RNG seeded, restoring the caller's RNG state after."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        yield
