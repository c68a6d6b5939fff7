"""A trial's identity and its data draws: the layer below both the search spaces and the trainables.

The search spaces plan trials, the trainables run them, and the tracking callback records
them; all three must agree on a trial's key, seed and class split, so these live here,
below all of them, and import nothing of theirs.

A trial config travels as one flat dict (Ray Tune's ``param_space``, MLflow's
``tactile_tune.config`` tag, the plan digest); :class:`TrialConfig` is how code reads and
filters it by what each key is for, so that no consumer keeps its own list of keys to skip.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

BEST_SEED_BASE = 1_000_000  # confirmation repeats' seeds; search seeds are hashed below it

# -- the nshot class splits ----------------------------------------------------------------
TASK_CLASSES = 6
SPLIT_SEED = 2018  # the splits are a fixed draw, shared by every sweep and method
INNER_SPLIT = 0  # the split whose knowledge classes an nshot search uses
INNER_VAL_CLASSES = TASK_CLASSES
INNER_SEED = 1  # the draw of the inner-validation classes (fixed: every trial sees the same)
INNER_METRIC = "val_acc"  # what an nshot search trial reports on those classes, and Optuna maximises


def draw_split(index: int, n_classes: int) -> tuple[list[int], list[int]]:
    """(task classes, knowledge classes) of split ``index``; independent of S."""
    perm = np.random.default_rng([SPLIT_SEED, index]).permutation(n_classes)
    return sorted(perm[:TASK_CLASSES].tolist()), sorted(perm[TASK_CLASSES:].tolist())


def inner_split(n_classes: int, split: int = INNER_SPLIT) -> tuple[list[int], list[int]]:
    """(inner-knowledge, inner-validation) classes: a fixed draw from the split's knowledge classes."""
    _, know = draw_split(split, n_classes)
    perm = np.random.default_rng([SPLIT_SEED, split, INNER_SEED]).permutation(know)
    return sorted(perm[INNER_VAL_CLASSES:].tolist()), sorted(perm[:INNER_VAL_CLASSES].tolist())


# -- keys and names --------------------------------------------------------------------------
def short_value(value) -> str:
    """A searched value as run names and reports spell it: floats to 3 significant digits."""
    return f"{value:.3g}" if isinstance(value, float) else str(value)


def complete_spec(spec: dict, trial_id: str) -> dict:
    """A suggested configuration's identity, filled in from its Ray trial id.

    Grid trials come with their key; a searched trial's config holds only the
    sampled values and the fixed ones.  The trainable and the MLflow callback
    both call this, so they agree.
    """
    if "key" in spec:
        return spec
    label = " ".join(f"{k}={short_value(spec[k])}" for k in spec["searched"])
    seed = int(hashlib.sha1(trial_id.encode()).hexdigest()[:7], 16) % BEST_SEED_BASE
    return {
        **spec,
        "key": f"{spec['space']}/search/{trial_id}",
        "value": label,
        "seed": seed,
        "repeat": 0,
        "run_name": f"{spec.get('arch', spec.get('method', spec['space']))} {label}",
    }


def trial_spec(trial) -> dict:
    """``complete_spec`` of a Ray Tune ``Trial``."""
    return complete_spec(trial.config["trial"], trial.trial_id)


# -- the config, read by group ---------------------------------------------------------------
@dataclass(frozen=True)
class TrialConfig:
    """One trial config, read by what each key is for; ``raw`` stays the wire format.

    The groups:

    - identity: which trial it is.  Its names (``NAMES``: key, run name, the study and
      value a table files it under, the studies that share it) say nothing about what it
      computes; its draw (``DRAW``: repeat, seed, nshot's class split) does.
    - search bookkeeping (``SEARCH``): which space and knobs a search varied.
    - the reading schedule (``SCHEDULE``): at which steps the trial is read, not what it trains.
    - runtime (``RUNTIME``): how it runs; two configs that differ only here give the same results.
    - hyperparameters: everything else.

    Every filter keeps the raw dict's key order, so the dicts built from it are the ones
    the code built before it had names for these groups.
    """

    raw: dict

    NAMES: ClassVar[frozenset[str]] = frozenset({"key", "run_name", "study", "value", "aliases"})
    DRAW: ClassVar[frozenset[str]] = frozenset({"repeat", "seed", "split"})
    SEARCH: ClassVar[frozenset[str]] = frozenset({"space", "searched", "knobs"})
    SCHEDULE: ClassVar[frozenset[str]] = frozenset({"read_at", "last_step"})
    RUNTIME: ClassVar[frozenset[str]] = frozenset({"threads"})

    def _without(self, *groups: frozenset[str]) -> dict:
        dropped = frozenset().union(*groups)
        return {k: v for k, v in self.raw.items() if k not in dropped}

    def hyperparameters(self) -> dict:
        """What the trial trains with, and nothing that names, schedules or places it."""
        return self._without(self.NAMES, self.DRAW, self.SEARCH, self.SCHEDULE, self.RUNTIME)

    def settings(self) -> dict:
        """The hyperparameters and the runtime: what a new trial of this configuration inherits."""
        return self._without(self.NAMES, self.DRAW, self.SEARCH, self.SCHEDULE)

    def computation(self) -> dict:
        """Everything that decides the trial's results: two configs equal here train the same thing.

        The names and the reading schedule go: studies that share a training differ only there.
        """
        return self._without(self.NAMES, self.SCHEDULE, self.RUNTIME)

    def without_runtime(self) -> dict:
        """What a resume must match: a different thread count computes the same trial."""
        return self._without(self.RUNTIME)

    def params(self) -> dict:
        """What a child run records as parameters: all but ``run_name``, which is the run's name."""
        return {k: v for k, v in self.raw.items() if k != "run_name"}

    def fresh_repeat(self, repeat: int, seed: int) -> dict:
        """The same configuration as a new repeat: without this trial's key, name and draw."""
        instance = {"key", "run_name", "repeat", "seed"}
        return {**{k: v for k, v in self.raw.items() if k not in instance}, "repeat": repeat, "seed": seed}
