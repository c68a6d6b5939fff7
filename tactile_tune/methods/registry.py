"""A registry of the n-shot methods, keyed by the paper's name.

Registering a class is what gets it listed by :func:`method_names`, built by
:func:`create_method`, and run through the contract tests in
``tests/methods/test_contract.py``.
"""

from __future__ import annotations

from typing import Any, TypeVar

from tactile_tune.errors import InputError
from tactile_tune.methods.base import FewShotMethod, KnowledgeContext

_METHODS: dict[str, type[FewShotMethod]] = {}
# Table I's order, then the easyfsl baselines; later registrations follow.
_ORDER = ("NK", "NN", "Siamese", "OL-FCL", "OL", "OL-opt", "OL-mean", "ProtoNet", "SimpleShot")

M = TypeVar("M", bound=type[FewShotMethod])


def register_method(cls: M) -> M:
    """Class decorator: register ``cls`` under ``cls.name``; a second class under a taken name is refused."""
    name = cls.name
    old = _METHODS.get(name)
    if old is not None and old is not cls:
        raise ValueError(f"method {name!r} is registered twice: by {old.__module__} and {cls.__module__}")
    _METHODS[name] = cls
    return cls


def method_names() -> list[str]:
    """All registered method names, in Table I's order (then the baselines)."""
    _load_builtin()
    known = [n for n in _ORDER if n in _METHODS]
    return known + sorted(n for n in _METHODS if n not in _ORDER)


def method_class(name: str) -> type[FewShotMethod]:
    _load_builtin()
    if name not in _METHODS:
        raise InputError(f"unknown method {name!r}; known: {', '.join(method_names())}")
    return _METHODS[name]


def create_method(name: str, knowledge: KnowledgeContext, **hparams: Any) -> FewShotMethod:
    """Build the method called ``name`` (e.g. ``"OL-mean"``) on a split's knowledge."""
    return method_class(name)(knowledge, **hparams)


def parse_methods(spec: str) -> list[str]:
    """Parse ``"all"`` or a comma-separated list such as ``"OL-mean,NK"``.

    Names match case-insensitively and come back in their registered spelling,
    in the order given, without duplicates.
    """
    names = method_names()
    if spec.strip().lower() == "all":
        return names
    by_lower = {n.lower(): n for n in names}
    out: list[str] = []
    for part in spec.split(","):
        key = part.strip().lower()
        if not key:
            continue
        if key not in by_lower:
            raise InputError(f"unknown method {part.strip()!r}; known: {', '.join(names)} (or 'all')")
        if by_lower[key] not in out:
            out.append(by_lower[key])
    if not out:
        raise InputError(f"no methods given in {spec!r}; known: {', '.join(names)} (or 'all')")
    return out


def _load_builtin() -> None:
    # Importing the modules runs their @register_method decorators.
    from tactile_tune.methods import nearest_neighbour, output_layer, prototypes, scratch  # noqa: F401
