"""A registry of model builders, in the style of timm's ``@register_model``.

Registering a builder is what gets it listed by ``tactile-tune list`` and
tested by ``tests/models/test_registry.py``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from tactile_tune.errors import InputError

if TYPE_CHECKING:  # torch is imported by the modules that build networks, not by their names
    import torch.nn as nn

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
    _load_builtin()
    return sorted(n for n in _MODELS if family is None or _FAMILIES[n] == family)


def model_cost(name: str) -> float:
    """A glove network's training cost per sample, relative to resnet10_v1 (``register_model``)."""
    _load_builtin()
    if name not in _COSTS:
        raise InputError(f"unknown glove network {name!r}; known: {', '.join(model_names('glove'))}")
    return _COSTS[name]


def create_model(name: str, **kwargs) -> nn.Module:
    _load_builtin()
    if name not in _MODELS:
        raise InputError(f"unknown model {name!r}; known: {', '.join(model_names())}")
    return _MODELS[name](**kwargs)


def _load_builtin() -> None:
    # Importing the modules runs their @register_model decorators.
    from tactile_tune.models import resnet, tactnet  # noqa: F401
