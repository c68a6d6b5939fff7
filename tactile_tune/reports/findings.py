"""Which of the glove paper's findings a sweep resolves, and what it would take for the rest.

A difference between two configurations is *resolved* when their 95% confidence
intervals (Student t over repeats) do not overlap: the means differ by more than
the two half-widths added together.  A paired difference (cluster against random
frames, scored on the same trained model) is resolved when its own interval
excludes zero.  Everything else reads "not resolved at this budget", with the
repeats that would resolve it if the observed means and spreads held
(:func:`repeats_needed`).  Nothing here decides what is true of the real data:
on the synthetic default the findings are about the synthetic model.

Configurations are chosen on validation top-1 and compared on test top-1, so the
choice of "best" does not use the numbers it is judged by.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from scipy import stats

from tactile_tune.reports.stats import fmt_short, summarize

MAX_REPEATS = 1000  # beyond this the answer is "more than 1000"
COLUMNS = ("study", "comparison", "test top-1 % (±95% CI)", "verdict")


@dataclass(frozen=True)
class Finding:
    study: str
    comparison: str  # "N=3 vs N=1"
    cells: str  # "62.1 ±3.2 vs 50.4 ±2.1", or a paired difference
    difference: float  # first minus second, a fraction
    resolved: bool
    needed: int | None  # repeats that would resolve it; None when resolved or not computable

    @property
    def verdict(self) -> str:
        sign = f"{100 * self.difference:+.1f}"
        if self.resolved:
            return f"resolved ({sign})"
        if self.needed is None:
            return f"not resolved at this budget ({sign}); no repeat count follows from the spread"
        more = f"more than {MAX_REPEATS}" if self.needed > MAX_REPEATS else f"about {self.needed}"
        return f"not resolved at this budget ({sign}); {more} repeats would resolve it"

    def row(self) -> tuple[str, str, str, str]:
        return (self.study, self.comparison, self.cells, self.verdict)


def repeats_needed(diff: float, spread: float) -> int | None:
    """The smallest n with ``t(0.975, n-1) * spread / sqrt(n) < |diff|``.

    ``spread`` is the sum of the two standard deviations (two configurations, each
    with its own interval) or the standard deviation of the paired differences.
    None when either is undefined; ``MAX_REPEATS + 1`` when no n up to the cap does.
    """
    if not (math.isfinite(diff) and math.isfinite(spread)) or diff == 0:
        return None
    if spread == 0:
        return 2
    for n in range(2, MAX_REPEATS + 1):
        if stats.t.ppf(0.975, n - 1) * spread / math.sqrt(n) < abs(diff):
            return n
    return MAX_REPEATS + 1


def separated(a: list[float], b: list[float]) -> tuple[float, bool, int | None]:
    """(mean a - mean b, whether the two 95% CIs are apart, repeats that would part them)."""
    return separated_summaries(summarize(a), summarize(b))


def separated_summaries(sa: dict, sb: dict) -> tuple[float, bool, int | None]:
    """:func:`separated` from two ``summarize`` results."""
    diff = sa["mean"] - sb["mean"]
    if sa["n"] < 2 or sb["n"] < 2:
        return diff, False, None
    resolved = abs(diff) > sa["ci95"] + sb["ci95"]
    return diff, resolved, None if resolved else repeats_needed(diff, sa["std"] + sb["std"])


def paired(diffs: list[float]) -> tuple[dict, bool, int | None]:
    """The summary of paired differences, whether its CI excludes 0, and the repeats needed."""
    s = summarize(diffs)
    if s["n"] < 2:
        return s, False, None
    resolved = abs(s["mean"]) > s["ci95"]
    return s, resolved, None if resolved else repeats_needed(s["mean"], s["std"])


def glove_findings(groups: dict) -> list[Finding]:
    """The findings of a glove grid sweep from ``collect``'s (study, value, epoch) groups."""
    finals = _finals(groups)
    out: list[Finding] = []
    out += _nframes(finals.get("nframes", {}))
    out += _lr(finals.get("lr", {}))
    out += _cluster(finals.get("nframes", {}))
    epochs = {str(e): g for (st, _, e), g in groups.items() if st == "epochs"}
    # An epoch read before the end of its trial's training was read off a learning curve.
    curve = {str(e) for (st, v, e) in groups if st == "epochs" and str(v) != str(e)}
    for study, cands in (("epochs", epochs), *((s, finals.get(s, {})) for s in ("batch_size", "dropout", "arch"))):
        out += _best_vs_worst(study, cands, curve if study == "epochs" else set())
    opt = finals.get("optimized", {})
    if "after" in opt and "before" in opt:
        out.append(_versus("optimized", "after vs before", opt["after"], opt["before"]))
    return out


def _finals(groups: dict) -> dict[str, dict[str, dict]]:
    """study -> value -> the metric lists at that value's last epoch read."""
    last: dict[tuple[str, str], int] = {}
    for study, value, epoch in groups:
        last[(study, value)] = max(epoch, last.get((study, value), epoch))
    out: dict[str, dict[str, dict]] = {}
    for (study, value), epoch in last.items():
        out.setdefault(study, {})[value] = groups[(study, value, epoch)]
    return out


def _mean(g: dict, metric: str) -> float:
    s = summarize(g[metric])
    return -math.inf if math.isnan(s["mean"]) else s["mean"]


def _versus(study: str, comparison: str, a: dict, b: dict) -> Finding:
    diff, resolved, needed = separated(a["test_top1"], b["test_top1"])
    cells = " vs ".join(fmt_short(summarize(g["test_top1"]), mark_single=False) for g in (a, b))
    return Finding(study, comparison, cells, diff, resolved, needed)


def _numeric(values) -> list[str]:
    return sorted(values, key=float)


def _nframes(cands: dict) -> list[Finding]:
    if len(cands) < 2 or "1" not in cands:
        return []
    top = _numeric(cands)[-1]
    return [_versus("nframes", f"N={top} vs N=1", cands[top], cands["1"])]


def _lr(cands: dict) -> list[Finding]:
    if len(cands) < 3:
        return []
    order = _numeric(cands)
    best = max(order, key=lambda v: _mean(cands[v], "val_top1"))
    ends = [v for v in (order[0], order[-1]) if v != best]
    what = "best by val" if len(ends) == 2 else "best by val is an end of the range"
    return [_versus("lr", f"{what}, {best}, vs {end}", cands[best], cands[end]) for end in ends]


def _cluster(cands: dict) -> list[Finding]:
    out = []
    for n in _numeric(cands):
        if int(n) < 2:
            continue
        g = cands[n]
        diffs = [c - r for r, c in zip(g["test_top1"], g["test_cluster_top1"]) if r is not None and c is not None]
        s, resolved, needed = paired(diffs)
        out.append(
            Finding(
                "cluster",
                f"N={n}: cluster − random, paired",
                fmt_short(s, signed=True, mark_single=False),
                s["mean"],
                resolved,
                needed,
            )
        )
    return out


def _best_vs_worst(study: str, cands: dict, curve: set[str] = frozenset()) -> list[Finding]:
    """``curve``: the values read off a learning curve (the epochs study), marked so."""
    if len(cands) < 2:
        return []
    by_val = sorted(cands, key=lambda v: _mean(cands[v], "val_top1"))
    best, worst = by_val[-1], by_val[0]

    def label(v: str) -> str:
        return (f"epoch {v}" if study == "epochs" else v) + (" (curve)" if v in curve else "")

    return [_versus(study, f"best by val, {label(best)}, vs worst, {label(worst)}", cands[best], cands[worst])]
