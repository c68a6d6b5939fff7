"""Two sweeps side by side: per configuration, each mean with its 95% CI, the
difference, and whether it is resolved (the two intervals apart), with the
repeats that would resolve it otherwise (``reports/findings.py``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from tactile_tune.errors import InputError
from tactile_tune.reports.document import status_line
from tactile_tune.reports.glove_tables import value_order
from tactile_tune.reports.record import SweepRecord
from tactile_tune.reports.stats import fmt_cell


@dataclass
class Comparison:
    key_names: tuple[str, ...]
    rows: list[tuple[tuple, str, dict, dict]]  # (key, metric, summary A, summary B)
    only_a: list[tuple]
    only_b: list[tuple]
    notes: list[str]


def cells(rec: SweepRecord) -> tuple[tuple[str, ...], dict[tuple, dict[str, dict]]]:
    """Configuration key -> metric -> summary (n, mean, std, ci95), as the report computes them:
    the sweep's space reads them (its ``compare_cells``)."""
    from tactile_tune.orchestrator.spaces import all_spaces

    space = all_spaces().get(rec.space)
    if space is None:
        raise InputError(f"cannot compare sweeps of search space {rec.space!r}")
    return space.compare_cells(rec)


def compare(a: SweepRecord, b: SweepRecord) -> Comparison:
    if a.space != b.space:
        raise InputError(
            f"sweep {a.name} is {a.space} and {b.name} is {b.space}: only sweeps of one search space compare"
        )
    names, ca = cells(a)
    _, cb = cells(b)
    rows = [(k, m, ca[k][m], cb[k][m]) for k in sorted(ca.keys() & cb.keys(), key=_order) for m in ca[k]]
    notes = []
    for what in ("data", "profile"):
        if a.tag(what) != b.tag(what):
            notes.append(f"{what} differs: {a.name} has {a.tag(what)}, {b.name} has {b.tag(what)}")
    for rec in (a, b):
        status = status_line(rec)
        if status:
            notes.append(status)
    return Comparison(
        names, rows, sorted(ca.keys() - cb.keys(), key=_order), sorted(cb.keys() - ca.keys(), key=_order), notes
    )


def verdict(sa: dict, sb: dict) -> str:
    """``yes`` (resolved) when the two 95% CIs are apart; else ``no`` with how many repeats each
    side would need, from the observed spreads; ``n/a`` when a side has no interval (one repeat).
    Short, so the cell fits an 80-column terminal."""
    from tactile_tune.reports.findings import MAX_REPEATS, separated_summaries

    if any(math.isnan(s["ci95"]) for s in (sa, sb)):
        return "n/a"
    _, resolved, needed = separated_summaries(sb, sa)
    if resolved:
        return "yes"
    if needed is None:
        return "no"
    return f"no (~{'>' + str(MAX_REPEATS) if needed > MAX_REPEATS else needed} repeats)"


def cell(s: dict) -> str:
    """``80.1 [78.9, 81.3]``: a mean and its 95% CI, in percent."""
    return fmt_cell(s, spread=False)


def label(names: tuple[str, ...], key: tuple) -> str:
    """``lr=0.01 @1`` for a glove configuration read at epoch 1, ``OL-mean n=1`` for nshot."""
    if names == ("study", "value", "epoch"):
        return f"{key[0]} {key[1]} @{key[2]}"
    return f"{key[0]} n={key[1]}"


def _order(key: tuple):
    return tuple(value_order(part) for part in key)
