"""A registry of the n-shot methods, keyed by the paper's name.

Registering a class is what gets it listed by :func:`method_names`, built by
:func:`create_method`, and run through the contract tests in
``tests/methods/test_contract.py``. The built-in methods are also declared in :data:`BUILTIN`,
so their names and knobs are known without importing torch (``tactile-tune list``, the plans);
a method's module is imported when its class is asked for.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any, NamedTuple, TypeVar

from tactile_tune.errors import InputError

if TYPE_CHECKING:  # torch is imported by the methods' modules, not by their names
    from tactile_tune.methods.base import FewShotMethod, KnowledgeContext


class Declared(NamedTuple):
    """A built-in method as its class declares it (``hparam_names``, ``unsearched``)."""

    module: str  # the module whose @register_method registers it
    hparams: tuple[str, ...] = ()
    unsearched: tuple[str, ...] = ()


# Table I's order, then the easyfsl baselines; later registrations follow.
# tests/methods/test_registry.py checks it against the classes the modules register.
BUILTIN: dict[str, Declared] = {
    "NK": Declared("tactile_tune.methods.scratch", ("lr", "epochs", "search_episodes", "batch_size")),
    "NN": Declared("tactile_tune.methods.nearest_neighbour"),
    "Siamese": Declared("tactile_tune.methods.nearest_neighbour"),
    "OL-FCL": Declared("tactile_tune.methods.output_layer", ("steps", "lr"), ("steps",)),
    "OL": Declared("tactile_tune.methods.output_layer", ("steps",)),
    "OL-opt": Declared("tactile_tune.methods.output_layer", ("steps", "s")),
    "OL-mean": Declared("tactile_tune.methods.output_layer", ("steps", "s")),
    "ProtoNet": Declared("tactile_tune.methods.prototypes"),
    "SimpleShot": Declared("tactile_tune.methods.prototypes"),
}

_METHODS: dict[str, type[FewShotMethod]] = {}

M = TypeVar("M", bound="type[FewShotMethod]")


def register_method(cls: M) -> M:
    """Class decorator: register ``cls`` under ``cls.name``; a second class under a taken name is refused."""
    name = cls.name
    old = _METHODS.get(name)
    if old is not None and old is not cls:
        raise ValueError(f"method {name!r} is registered twice: by {old.__module__} and {cls.__module__}")
    _METHODS[name] = cls
    return cls


def method_names() -> list[str]:
    """All method names, in Table I's order (then the baselines, then those registered since)."""
    return list(BUILTIN) + sorted(n for n in _METHODS if n not in BUILTIN)


def method_class(name: str) -> type[FewShotMethod]:
    if name in BUILTIN and name not in _METHODS:
        importlib.import_module(BUILTIN[name].module)  # its @register_method runs
    if name not in _METHODS:
        raise InputError(f"unknown method {name!r}; known: {', '.join(method_names())}")
    return _METHODS[name]


def load_builtin() -> None:
    """Import every built-in method's module (a test's scratch registry starts from them)."""
    for name in BUILTIN:
        method_class(name)


def method_hparams(name: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``(hparam_names, unsearched)`` of the method, a built-in's without importing it."""
    if name in BUILTIN:
        return BUILTIN[name].hparams, BUILTIN[name].unsearched
    cls = method_class(name)
    return tuple(cls.hparam_names), tuple(getattr(cls, "unsearched", ()))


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
