"""Typed trial configs: one frozen dataclass per space, the one place its schema lives.

A trial config travels as a flat dict, the *wire* (Ray Tune's ``param_space``, MLflow's
``tactile_tune.config`` tag, the plan digest).  Each space declares its keys once, here, as the
fields of a :class:`WireConfig`:

- a field's type is what the trainable reads; a field without a default is required (what
  ``rerun`` checks a record for, ``Space.required``);
- a field's default is what a wire dict *without* the key means: an older record, or a
  setting a sweep did not set.  The trainables read no other defaults;
- a field declared with ``rule=(type, low, high, low is open)`` may be set with ``--set``
  (``settable()``, the rules ``search_spaces.base.parse_settings`` applies).

``from_wire`` reads a dict; ``to_wire`` writes back exactly the keys it was given, in the
fields' order, plus any key no field names (``extra``: a searched method's knobs), so a
plan's wire dict is what it was before the configs had types.  This module is layer 1: the
plans (``search_spaces``) build these, the trainables read them, and it imports neither.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields, replace
from typing import Any, ClassVar, Self


def setting(default: Any = MISSING, *, rule: tuple | None = None) -> Any:
    """A config field: ``default`` is what its absence means (none: required); ``rule`` makes it
    settable with ``--set`` (type, low, high, low is open)."""
    meta = {"rule": rule} if rule else {}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: type(default)(default), metadata=meta)
    return field(default=default, metadata=meta)


NAME = (str, None, None, False)  # a name: its space checks it against the known ones


@dataclass(frozen=True, kw_only=True)
class WireConfig:
    """What every space's config shares: the wire round trip and the derived schema."""

    given: frozenset[str] = field(default=frozenset(), repr=False, compare=False)
    extra: dict = field(default_factory=dict, repr=False, compare=False)

    _BOOK: ClassVar[frozenset[str]] = frozenset({"given", "extra"})

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        """The wire keys this space declares, in wire order."""
        return tuple(f.name for f in fields(cls) if f.name not in cls._BOOK)

    @classmethod
    def from_wire(cls, wire: Mapping) -> Self:
        """Read a wire dict; a required key it lacks is refused, naming it."""
        known = set(cls.keys())
        missing = [k for k in cls.required() if k not in wire]
        if missing:
            raise KeyError(f"{cls.__name__} needs {missing[0]!r}")
        values = {k: v for k, v in wire.items() if k in known}
        extra = {k: v for k, v in wire.items() if k not in known}
        return cls(**values, given=frozenset(values), extra=extra)

    @classmethod
    def of(cls, **values) -> Self:
        """A config from its wire keys as arguments (a plan builds its trials so)."""
        return cls.from_wire(values)

    @classmethod
    def read(cls, config: Mapping | WireConfig) -> Self:
        """``config`` as this class: a wire dict read, an instance as it is."""
        return config if isinstance(config, cls) else cls.from_wire(config)

    def to_wire(self) -> dict:
        """The wire dict: the keys given, in the fields' order, then the extra ones."""
        return {**{k: getattr(self, k) for k in self.keys() if k in self.given}, **self.extra}

    def but(self, **changes) -> Self:
        """A copy with ``changes``, which its wire then carries."""
        return replace(self, **changes, given=self.given | set(changes), extra=self.extra)

    def get(self, key: str, default: Any = None) -> Any:
        """A wire key's value, a field's or an extra one's."""
        return getattr(self, key) if key in self.keys() else self.extra.get(key, default)

    @classmethod
    def required(cls) -> tuple[str, ...]:
        """The keys without a default: what a recorded config must hold."""
        return tuple(
            f.name
            for f in fields(cls)
            if f.name not in cls._BOOK and f.default is MISSING and f.default_factory is MISSING
        )

    @classmethod
    def default(cls, key: str) -> Any:
        """What a wire dict without ``key`` means."""
        f = {f.name: f for f in fields(cls)}[key]
        return f.default if f.default_factory is MISSING else f.default_factory()

    @classmethod
    def settable(cls) -> dict[str, tuple]:
        """The ``--set`` keys among the fields, each with its rule (type, low, high, low is open)."""
        return {f.name: f.metadata["rule"] for f in fields(cls) if "rule" in f.metadata}


@dataclass(frozen=True, kw_only=True)
class GloveTrial(WireConfig):
    """One glove_grid trial (``docs/protocol_glove.md``), in its wire order."""

    arch: str = setting(rule=NAME)
    lr: float = setting(rule=(float, 0.0, 1.0, True))
    epochs: int = setting(rule=(int, 1, 100_000, False))
    batch_size: int = setting(rule=(int, 1, 65_536, False))
    dropout: float = setting(rule=(float, 0.0, 0.99, False))
    n_frames: int = setting(rule=(int, 1, 8, False))
    lr_period: float = setting(rule=(float, 0.0, None, True))
    # "auto", "fp32", "bf16" or "fp16"; a record from before the option has none, and ran in
    # fp32, or fp16 where it has the old ``amp`` flag (``requested_precision``).
    precision: str | None = setting(None, rule=NAME)
    protocol: int = setting(1)  # the glove protocol's version; records before versions were protocol 1
    # The frames' scaling (data/stag.py): a sweep-wide data option, on the trial only where set.
    normalization: str = setting("stag", rule=NAME)
    # How N > 1 frames are fused (models/resnet.py): "conv", STAG's 1x1 head, or "mean", the
    # parameter-free mean of the frames' maps.  On the trial only where a sweep sets it.
    fusion: str = setting("conv", rule=NAME)
    # Where BatchNorm computes under bf16 or fp16 autocast (models/batchnorm.py): "autocast", in
    # whatever dtype arrives, or "fp32".  On the trial only where a sweep sets it.
    batchnorm: str = setting("autocast", rule=NAME)
    study: str = setting("")
    value: str = setting("")
    repeat: int = setting(0)
    # The trial's seed.  As ``--set``, the first repeat's: repeat r trains with seed + r, and a
    # second run with another base is an independent replication of the same grid.
    seed: int = setting(rule=(int, 0, 100_000, False))
    samples_per_epoch: int | None = setting(None, rule=(int, 1, None, False))  # None: every anchor
    # Fault injection, for testing a sweep's resilience: the trial raises at this epoch.
    fail_at_epoch: int | None = setting(None, rule=(int, 1, None, False))
    threads: int = setting(1)
    read_at: list = setting([])  # the epochs a learning-curve study reads, besides the last
    aliases: list = setting([])  # the other studies' cells this trial's computation also fills
    key: str = setting("")
    run_name: str = setting("")
    space: str = setting("")  # a searched trial's: its space, and the keys it varied
    searched: list = setting([])
    amp: bool = setting(False)  # the old fp16 flag, read only from old records

    def requested_precision(self) -> str:
        """The precision the trial asked for (``auto`` unresolved)."""
        return self.precision or ("fp16" if self.amp else "fp32")


@dataclass(frozen=True, kw_only=True)
class NShotTrial(WireConfig):
    """One nshot trial, a class split (``docs/data_materials.md``), in its wire order.

    An nshot search's trial (``searched`` set) carries its method's knobs as extra keys."""

    knowledge_lr: float = setting(rule=(float, 0.0, 1.0, True))
    # TactNet-II's L2: fixed where given, else searched per split over ``l2_grid``.
    l2: float | None = setting(None, rule=(float, 0.0, 1.0, False))
    margin: float | None = setting(None, rule=(float, 0.0, None, True))  # read only with a Siamese twin
    feature_dim: int = setting(rule=(int, 2, 4096, False))
    precision: str = setting("fp32", rule=NAME)  # records from before the option ran fp32
    knowledge_epochs: int = setting(rule=(int, 1, 10_000, False))
    finetune_steps: int = setting(rule=(int, 1, 100_000, False))
    nk_epochs: int = setting(rule=(int, 1, 10_000, False))
    nk_steps: int = setting(0, rule=(int, 1, 1_000_000, False))  # records before it: the epoch budget alone
    nk_search_episodes: int = setting(1, rule=(int, 1, 1000, False))  # records before it: one episode
    siamese_epochs: int | None = setting(None, rule=(int, 1, 10_000, False))  # read only with a Siamese twin
    siamese_pairs: int | None = setting(None, rule=(int, 2, 10_000_000, False))
    l2_grid: list = setting([])
    l2_epochs: int = setting(0)
    study: str = setting("")
    split: int = setting()
    repeat: int = setting(0)
    seed: int = setting()
    methods: list = setting([])
    shots: list = setting()
    runs: int = setting()
    threads: int = setting(1)
    s_factors: list = setting([])  # Fig. 5's multiples of OL-mean's strength, on the transfer study
    tuned: dict = setting({})  # a search's best knobs per method, scored as ``<method>-tuned``
    value: str = setting("")
    key: str = setting("")
    run_name: str = setting("")
    # An nshot search trial's: its space, method, the knobs searched and all of them, the step it reports at.
    space: str = setting("")
    method: str = setting("")
    searched: list = setting([])
    knobs: list = setting([])
    last_step: int = setting(1)

    def knob_values(self) -> dict:
        """A search trial's method knobs, by name."""
        return {k: self.get(k) for k in self.knobs}
