"""What every search space hands the orchestrator: a plan of keyed trials."""

from __future__ import annotations

import hashlib
import json
import math
import reprlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from tactile_tune.errors import InputError
from tactile_tune.trials import TrialConfig


@dataclass(frozen=True)
class TrialSpec:
    """One trial: what the trainable receives as ``config["trial"]``, plus its identity.

    ``key`` is derived only from what the trial computes (space, study, the
    values that vary, the repeat or split index), e.g.
    ``glove_grid/lr/lr=0.001/repeat=3``.  Resume and deduplication work by it.
    """

    key: str
    study: str
    repeat: int
    run_name: str
    config: dict[str, Any]
    read_at: tuple[int, ...] = ()  # epochs at which a learning-curve study is read

    def wire(self) -> dict[str, Any]:
        """What Ray Tune hands the trainable as ``config["trial"]``: the config with the trial's
        identity (key, run name, study, repeat) from these fields, so that the MLflow writer and
        the reports find it whatever keys a space's configs hold.  A config that holds the study
        and repeat already keeps its key order: every built-in plan's wire dict is what it was."""
        return {**self.config, "key": self.key, "run_name": self.run_name, "study": self.study, "repeat": self.repeat}


@dataclass(frozen=True)
class Race:
    """``--repeats auto``: every value gets ``n_min`` repeats, then repeats go to the comparisons
    still open, up to ``n_max``, while ``budget_s`` lasts (None: no budget).  ``references``: a
    space file's reference value per study.  The budget is not part of the plan a resume must
    match: a resume may be given another."""

    n_min: int
    n_max: int
    budget_s: float | None
    references: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class SweepPlan:
    space: str
    study: str
    profile: str
    trials: list[TrialSpec]
    description: str
    options: dict[str, Any] = field(default_factory=dict)
    search: Any = None  # a search_spaces.search.Search: trials suggested as the sweep runs
    race: Race | None = None  # --repeats auto: ``trials`` are the grid at race.n_max repeats, raced

    @property
    def total(self) -> int:
        """Trials the sweep will run: the grid's, or the search's plus its confirmation repeats."""
        return len(self.trials) if self.search is None else self.search.trials + self.search.repeats

    def digest(self) -> str:
        """What a resume must match: every trial's key and config (precision included), the search.

        A sweep's parent run records it; it depends only on what the plan runs, never on what
        else is registered (a profile names its methods, ``search_spaces/nshot.py``)."""
        rows = [[t.key, TrialConfig(t.config).without_runtime()] for t in self.trials]
        text = json.dumps(rows, sort_keys=True, default=str)
        if self.search is not None:
            text += self.search.to_json()
        return hashlib.sha1(text.encode()).hexdigest()[:16]

    def __post_init__(self):
        keys = [t.key for t in self.trials]
        if len(set(keys)) != len(keys):
            raise AssertionError("two trials of one sweep share a key")


def parse_sets(pairs: list[str]) -> dict[str, str]:
    """``["epochs=5", "arch=resnet18"]`` -> ``{"epochs": "5", "arch": "resnet18"}``."""
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise InputError(f"bad --set {pair!r}: expected key=value")
        out[key.strip()] = value.strip()
    return out


def check_profile(profile, profiles: Mapping, where: str | None = None) -> None:
    """Refuse a profile the space does not have, naming the ones it has.

    ``where`` names the file a profile came from (a YAML space); a command line's is shown as typed.
    """
    if profile not in profiles:
        named = f"{shown(profile)} in {where}" if where else repr(profile)
        raise InputError(f"unknown profile {named}; known: {', '.join(profiles)}")


def parse_settings(sets: dict[str, str], settable: Mapping[str, tuple], space: str = "") -> dict:
    """``--set`` values, each converted and range-checked by its ``settable`` entry (type, low,
    high, low is open); a ``str`` key is a name, kept as given (its space checks the names).
    A key that is not settable is refused, naming the known ones (and ``space``, if given)."""
    out = {}
    for key, raw in sets.items():
        if key not in settable:
            where = f" for {space}" if space else ""
            raise InputError(f"unknown --set key {key!r}{where}; known: {', '.join(settable)}")
        out[key] = parse_setting(key, raw, settable[key])
    return out


def parse_setting(key: str, raw: str, rule: tuple):
    """One ``--set`` value by its rule (type, low, high, low is open): a name is kept as given."""
    kind, lo, hi, lo_open = rule
    return raw if kind is str else typed(key, raw, kind, lo, hi, lo_open)


def typed(key: str, raw: str, kind: type, lo: float | None = None, hi: float | None = None, lo_open: bool = False):
    """Convert one ``--set`` value and check its range, naming the key on failure."""
    try:
        value = kind(raw)
    except ValueError:
        raise InputError(f"bad value for {key}: {raw!r} is not {kind.__name__}") from None
    if kind is float and not math.isfinite(value):
        raise InputError(f"bad value for {key}: {raw!r} is not a finite number")
    if lo is not None and (value <= lo if lo_open else value < lo):
        raise InputError(f"{key}={raw} is out of range: must be {'>' if lo_open else '>='} {lo:g}")
    if hi is not None and value > hi:
        raise InputError(f"{key}={raw} is out of range: must be <= {hi:g}")
    return value


_SHOWN = reprlib.Repr()
_SHOWN.maxlevel, _SHOWN.maxlist, _SHOWN.maxdict, _SHOWN.maxstring, _SHOWN.maxlong = 3, 6, 6, 40, 40


def shown(value: Any) -> str:
    """A user's value in an error message, cut short: a YAML alias can nest a billion items."""
    text = _SHOWN.repr(value)  # reprlib stops early; the cut keeps the line short
    return text if len(text) <= 80 else text[:77] + "..."


def fmt(value: Any) -> str:
    """A short, stable spelling of a grid value for keys and run names."""
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)
