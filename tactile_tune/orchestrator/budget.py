"""``--budget``: what a trial costs on this machine, and whether the first pass fits.

A trial's seconds are its expected cost (``Space.cost``, the ETA's model: epochs
x N frames x the network's relative cost, plus one unit for its start) times the seconds one
unit takes here.  Before any trial has run, that rate is measured by one real epoch of the
grid's cheapest trial in this process (``trainables.glove.epoch_seconds``); as trials end, the
seconds they took (Ray's ``time_total_s``, which counts the slots sharing the machine) take its
place.  The rate is common to every trial, so it changes only what fits in the budget, never
which repeat the racing prefers.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from tactile_tune.orchestrator.progress import duration


class CostModel:
    """``cost(config)``: a trial's expected seconds, ``units(config)`` (its space's ``Space.cost``)
    times the rate.  ``observe(config, seconds)``: a trial that ended, which from then on sets the
    rate (seconds of the trials that ended over their units)."""

    def __init__(self, first_rate: float, units: Callable[[dict], float]):
        if not (math.isfinite(first_rate) and first_rate > 0):
            raise ValueError(f"a rate must be a positive number of seconds, got {first_rate}")
        self.first_rate, self.units_of = first_rate, units
        self.seconds = self.units = 0.0

    @property
    def rate(self) -> float:
        return self.seconds / self.units if self.units > 0 else self.first_rate

    def __call__(self, config: dict) -> float:
        return self.rate * self.units_of(config)

    def observe(self, config: dict, seconds) -> None:
        if isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0:
            self.seconds += float(seconds)
            self.units += self.units_of(config)


def calibrate(trials, bundle, units: Callable[[dict], float]) -> tuple[float, dict]:
    """(seconds per unit, the trial measured): one epoch of the cheapest trial per epoch."""
    from tactile_tune.trainables.glove import epoch_seconds

    cheapest = min(trials, key=lambda t: (per_epoch_units(t.config, units), t.key)).config
    seconds = epoch_seconds(bundle, cheapest)
    return seconds / per_epoch_units(cheapest, units), cheapest


def per_epoch_units(cfg: dict, units: Callable[[dict], float]) -> float:
    """The units of one epoch of ``cfg`` (its expected cost without the start's unit)."""
    return units({**cfg, "epochs": 1}) / 2


def first_pass_line(first_pass_s: float, slots: int, budget_s: float | None, trials: int) -> str:
    """What the run says up front about its first pass: the projected time against the budget."""
    wall = first_pass_s / max(1, slots)
    head = f"first pass: {trials} trial(s), projected {duration(wall)} on {slots} slot(s)"
    if budget_s is None:
        return f"{head}; no budget: racing then runs until every comparison is settled"
    order = "the headline studies run and are raced first, then the others"
    if wall <= budget_s:
        return f"{head}, within the budget of {duration(budget_s)}; {order}, and racing fills the rest"
    return (
        f"{head}: more than the budget of {duration(budget_s)}; {order}, and what the budget "
        f"does not reach is reported 'not run: budget'"
    )
