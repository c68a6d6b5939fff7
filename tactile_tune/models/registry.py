"""A registry of model builders, in the style of timm's ``@register_model``.

Registering a builder is what gets it listed by ``tactile-tune list`` and
tested by ``tests/models/test_registry.py``. The built-in networks are also declared in
:data:`BUILTIN`, by name, family and module, so their names are known without importing torch
(``tactile-tune list`` and the plans); a builder's module is imported when it is built or costed.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from tactile_tune.errors import InputError

if TYPE_CHECKING:  # torch is imported by the modules that build networks, not by their names
    import torch.nn as nn

# The built-in networks: name -> (family, the module whose @register_model registers it).
# tests/models/test_registry.py checks it against what importing the modules registers.
BUILTIN: dict[str, tuple[str, str]] = {
    "resnet10_v1": ("glove", "tactile_tune.models.resnet"),
    "resnet18": ("glove", "tactile_tune.models.resnet"),
    "resnet18_3x3": ("glove", "tactile_tune.models.resnet"),
    "resnet50": ("glove", "tactile_tune.models.resnet"),
    "resnet50_3x3": ("glove", "tactile_tune.models.resnet"),
    "tactnet2": ("nshot", "tactile_tune.models.tactnet"),
}
# The options a glove network takes, named here so a plan checks them without importing torch:
FUSIONS = ("conv", "mean")  # how N > 1 frames' maps become one: STAG's 1x1 conv head, or their mean
BATCHNORMS = ("autocast", "fp32")  # where a glove trial's BatchNorm computes under autocast

_MODELS: dict[str, Callable[..., nn.Module]] = {}
_FAMILIES: dict[str, str] = {}
_COSTS: dict[str, float] = {}


def register_model(
    family: str, cost: float | None = None
) -> Callable[[Callable[..., nn.Module]], Callable[..., nn.Module]]:
    """Register a builder under its function name; ``family`` is ``glove`` or ``nshot``.

    A glove network states its ``cost``: seconds per training sample relative to ResNet10-v1 at
    N = 1 (measured, ``docs/benchmarks.md``), which the ETA, ``--budget`` and the grid's trial
    order weigh it by; without one it is refused rather than guessed.
    A second builder under a taken name is refused, as :func:`~tactile_tune.methods.registry.register_method`
    refuses a second method: overwriting would silently change what a recorded trial's model name builds.
    """
    if family == "glove" and not (isinstance(cost, (int, float)) and math.isfinite(cost) and cost > 0):
        raise ValueError(f"a glove network states its cost relative to resnet10_v1 (a positive number), got {cost!r}")

    def deco(fn: Callable[..., nn.Module]) -> Callable[..., nn.Module]:
        name = fn.__name__
        old = _MODELS.get(name)
        if old is not None and old is not fn:
            raise ValueError(f"model {name!r} is registered twice: by {old.__module__} and {fn.__module__}")
        _MODELS[name] = fn
        _FAMILIES[name] = family
        if cost is not None:
            _COSTS[name] = float(cost)
        return fn

    return deco


def model_names(family: str | None = None) -> list[str]:
    """The declared built-in networks and those registered since, of ``family`` if given."""
    families = {n: f for n, (f, _) in BUILTIN.items()} | _FAMILIES
    return sorted(n for n, f in families.items() if family is None or f == family)


def model_cost(name: str) -> float:
    """A glove network's training cost per sample, relative to resnet10_v1 (``register_model``)."""
    _load(name)
    if name not in _COSTS:
        raise InputError(f"unknown glove network {name!r}; known: {', '.join(model_names('glove'))}")
    return _COSTS[name]


def create_model(name: str, **kwargs) -> nn.Module:
    _load(name)
    if name not in _MODELS:
        raise InputError(f"unknown model {name!r}; known: {', '.join(model_names())}")
    return _MODELS[name](**kwargs)


def _load(name: str) -> None:
    # Importing a built-in network's module runs its @register_model decorator.
    if name in BUILTIN and name not in _MODELS:
        importlib.import_module(BUILTIN[name][1])


def load_builtin() -> None:
    """Import every built-in network's module (a test's scratch registry starts from them)."""
    for name in BUILTIN:
        _load(name)
