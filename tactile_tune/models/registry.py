"""A registry of model builders, in the style of timm's ``@register_model``.

Registering a builder is what gets it listed by ``tactile-tune list`` and
tested by ``tests/models/test_registry.py``.
"""

from __future__ import annotations

from collections.abc import Callable

import torch.nn as nn

from tactile_tune.errors import InputError

_MODELS: dict[str, Callable[..., nn.Module]] = {}
_FAMILIES: dict[str, str] = {}


def register_model(family: str) -> Callable[[Callable[..., nn.Module]], Callable[..., nn.Module]]:
    """Register a builder under its function name; ``family`` is ``glove`` or ``nshot``.

    A second builder under a taken name is refused, as :func:`~tactile_tune.methods.registry.register_method`
    refuses a second method: overwriting would silently change what a recorded trial's model name builds.
    """

    def deco(fn: Callable[..., nn.Module]) -> Callable[..., nn.Module]:
        name = fn.__name__
        old = _MODELS.get(name)
        if old is not None and old is not fn:
            raise ValueError(f"model {name!r} is registered twice: by {old.__module__} and {fn.__module__}")
        _MODELS[name] = fn
        _FAMILIES[name] = family
        return fn

    return deco


def model_names(family: str | None = None) -> list[str]:
    _load_builtin()
    return sorted(n for n in _MODELS if family is None or _FAMILIES[n] == family)


def create_model(name: str, **kwargs) -> nn.Module:
    _load_builtin()
    if name not in _MODELS:
        raise InputError(f"unknown model {name!r}; known: {', '.join(model_names())}")
    return _MODELS[name](**kwargs)


def _load_builtin() -> None:
    # Importing the modules runs their @register_model decorators.
    from tactile_tune.models import resnet, tactnet  # noqa: F401
