"""Searches instead of grids: Optuna samplers over the grid studies' parameters, or
over one n-shot method's knobs (``nshot_search.py``).

A search has no trial list up front: Ray Tune's ``OptunaSearch`` suggests each
configuration.  Such a trial's identity comes from its Ray trial id, which Ray
keeps across ``--resume``: key ``<space>/search/<trial id>``, and a seed
hashed from it, so no two suggestions share a seed (``tactile_tune.trials.complete_spec``).

A lucky seed must not win: after the search, the best configuration (by the
search's metric, among trials that ran to the end) goes through a confirmation
phase that the space builds: glove trains it again ``repeats`` times with fresh
seeds, and the report gives those repeats' mean and 95% CI beside the paper's
optimised configuration; nshot runs the protocol's class splits with the best
and the default knobs.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

from tactile_tune.errors import InputError
from tactile_tune.search_spaces.base import shown

SAMPLERS = ("tpe", "random", "qmc")
SCHEDULERS = ("fifo", "asha")
MAX_TRIALS = 10_000  # a search's trials, and a grid's (the paper's full grid is a few hundred)


@dataclass(frozen=True)
class Dist:
    """A distribution, spelled as in a YAML space: ``{loguniform: [1e-5, 1e-1]}``."""

    kind: str
    args: tuple

    KINDS = {"loguniform": 2, "uniform": 2, "randint": 2, "choice": None}

    def __post_init__(self):
        if self.kind not in self.KINDS:
            raise InputError(f"unknown distribution {shown(self.kind)}; known: {', '.join(self.KINDS)}")
        want = self.KINDS[self.kind]
        if want is not None and len(self.args) != want:
            raise InputError(f"{self.kind} takes [low, high], got {shown(list(self.args))}")
        if self.kind == "choice" and not self.args:
            raise InputError("choice needs at least one value")
        if want is not None:
            lo, hi = self.args
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in self.args):
                raise InputError(f"{self.kind} bounds must be numbers, got {shown(list(self.args))}")
            if not all(math.isfinite(v) for v in self.args):
                raise InputError(f"bad {self.kind} bounds {list(self.args)}: need finite numbers")
            if not lo < hi or (self.kind == "loguniform" and lo <= 0):
                raise InputError(
                    f"bad {self.kind} bounds {list(self.args)}: need 0 < low < high"
                    if self.kind == "loguniform"
                    else f"bad {self.kind} bounds {list(self.args)}: need low < high"
                )

    def to_tune(self):
        from ray import tune

        if self.kind == "choice":
            return tune.choice(list(self.args))
        if self.kind == "randint":  # inclusive high, as a user reads it
            return tune.randint(int(self.args[0]), int(self.args[1]) + 1)
        return getattr(tune, self.kind)(*map(float, self.args))

    def to_json(self) -> dict:
        return {self.kind: list(self.args)}

    def describe(self) -> str:
        return f"{self.kind}{list(self.args)}"


@dataclass(frozen=True)
class Search:
    params: dict[str, Dist]
    trials: int
    base: dict  # every suggestion's fixed config
    sampler: str = "tpe"
    scheduler: str = "fifo"
    repeats: int = 1  # confirmation repeats of the best configuration
    seed: int = 0  # the sampler's seed
    metric: str = "val_top1"  # what Optuna maximises; the winner is picked by it

    def __post_init__(self):
        if self.sampler not in SAMPLERS:
            raise InputError(f"unknown sampler {self.sampler!r}; known: {', '.join(SAMPLERS)}")
        if self.scheduler not in SCHEDULERS:
            raise InputError(f"unknown scheduler {self.scheduler!r}; known: {', '.join(SCHEDULERS)}")
        if self.trials < 1:
            raise InputError(f"--trials={self.trials} is out of range: must be >= 1")
        if self.trials > MAX_TRIALS:
            raise InputError(f"--trials={self.trials} is out of range: must be <= {MAX_TRIALS}")
        if not self.params:
            raise InputError("the search has nothing to search: every parameter is fixed")

    def to_json(self) -> str:
        """What the parent run records (tag ``tactile_tune.search``) and a resume must match."""
        return json.dumps(
            {
                "params": {k: d.to_json() for k, d in self.params.items()},
                "trials": self.trials,
                "sampler": self.sampler,
                "scheduler": self.scheduler,
                "repeats": self.repeats,
                "seed": self.seed,
                "base": self.base,
                # only where it is not the glove default: older sweeps' records stay valid
                **({"metric": self.metric} if self.metric != "val_top1" else {}),
            },
            sort_keys=True,
            default=str,
        )


def dists_from_json(text: str) -> dict[str, Dist]:
    return {k: Dist(*next(iter(v.items()))) for k, v in json.loads(text)["params"].items()}


def make_sampler(name: str, seed: int):
    import optuna

    if name == "tpe":
        return optuna.samplers.TPESampler(seed=seed)
    if name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    return optuna.samplers.QMCSampler(seed=seed)
