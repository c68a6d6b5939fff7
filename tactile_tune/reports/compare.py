"""Two sweeps side by side: per configuration, each mean with its 95% CI, the difference, and
whether it is resolved, with the repeats 80% power would need otherwise.

The rule is ``reports/stats.py``'s: Welch's test of B against A per configuration and metric (two
sweeps need not share seeds, so nothing is paired), Holm's correction over the rows that share a
study (glove) or a method (nshot) and a metric.  An nshot cell's repeats are its class splits: the
runs within a split share one knowledge network and one set of task classes."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from tactile_tune.errors import InputError
from tactile_tune.reports.document import status_line
from tactile_tune.reports.glove_tables import value_order
from tactile_tune.reports.record import SweepRecord
from tactile_tune.reports.stats import MAX_REPEATS, compare_summaries, fmt_cell, holm_adjusted, repeats_for_power


@dataclass
class Comparison:
    key_names: tuple[str, ...]
    rows: list[tuple[tuple, str, dict, dict]]  # (key, metric, summary A, summary B)
    only_a: list[tuple]
    only_b: list[tuple]
    notes: list[str]
    verdicts: list[str] = field(default_factory=list)  # one per row: see :func:`verdicts`


def cells(rec: SweepRecord) -> tuple[tuple[str, ...], dict[tuple, dict[str, dict]]]:
    """Configuration key -> metric -> summary (n, mean, std, ci95), as the report computes them:
    the sweep's space reads them (its ``compare_cells``)."""
    from tactile_tune.search_spaces.registry import all_spaces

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
    only_a, only_b = sorted(ca.keys() - cb.keys(), key=_order), sorted(cb.keys() - ca.keys(), key=_order)
    return Comparison(names, rows, only_a, only_b, notes, verdicts(rows))


def verdicts(rows: list[tuple[tuple, str, dict, dict]]) -> list[str]:
    """Each row's verdict: Welch's test of B - A, Holm-adjusted over the rows of its family (the
    same first key part, a study or a method, and the same metric)."""
    tests = [compare_summaries(sb, sa) for _, _, sa, sb in rows]
    families: dict[tuple, list[int]] = {}
    for i, (key, metric, _, _) in enumerate(rows):
        families.setdefault((key[0], metric), []).append(i)
    out = [""] * len(rows)
    for members in families.values():
        adjusted = holm_adjusted([tests[i].p for i in members])
        for i, p in zip(members, adjusted):
            out[i] = verdict(tests[i], float(p), len(members))
    return out


def verdict(test, p_holm: float, family: int = 1) -> str:
    """``yes`` (resolved: Holm-adjusted p at most 0.05); else ``no`` with the repeats per side that
    would give 80% power for the observed difference at the observed spread (``no (~5 repeats)``);
    ``n/a`` when a side has one repeat.  Short, so the cell fits an 80-column terminal."""
    if not math.isfinite(p_holm):
        return "n/a"
    if p_holm <= 0.05:
        return "yes"
    needed = repeats_for_power(test.diff, test.sd, paired=False, family=family)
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
