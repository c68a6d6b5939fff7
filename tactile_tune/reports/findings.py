"""The glove paper's claims, tested study by study on a sweep's test top-1.

Each study states what the paper claims as a family of comparisons fixed before any result is
seen (``claims``): more frames than one help, and on the paper profile N = 7 beats every other
N; the paper's lr, batch size and dropout beat each other value; ResNet10-v1 beats ResNet18 and
ResNet50; "after" beats "before"; the longest training beats each shorter one; cluster frames
beat random ones at each N.  A study the paper does not know (a user's space file) has no
claimed winner: its first grid point (each axis's first value in the file) is the reference,
compared two-sided with every other point.

Every comparison is tested with ``reports/stats.py``'s rule: paired per seed where the two cells
share repeats (every configuration of one study trains repeat r with the same seed: the same
data order and evaluation draws, and the same initial weights where the shapes match; cluster
and random frames score one trained model), Welch's test where they do not; Holm's correction
over the study's family.  A verdict reads *supported* (resolved in the paper's direction),
*contradicted* (resolved the other way) or *not resolved*; on synthetic data a contradiction is
a finding about the generator and this budget, not about the paper.  For what is not resolved,
the repeats that would give 80% power, for the paper's own difference where it gives one (Tables
1 and 2), else for the observed one, each labelled so.

Nothing is chosen on the numbers it is judged by: no comparison is picked on validation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tactile_tune.reports import paper
from tactile_tune.reports.glove_tables import value_order
from tactile_tune.reports.stats import (
    MAX_REPEATS,
    POWER,
    Test,
    compare_paired,
    compare_unpaired,
    fmt_pct,
    fmt_short,
    holm_adjusted,
    is_resolved,
    repeats_for_power,
    summarize,
    verdict,
)

COLUMNS = ("study", "comparison", "test top-1 % (±95% CI)", "verdict")
SYNTHETIC_NOTE = "on synthetic data: a finding about the generator and this budget"
# The paper's chosen values (its "after" configuration and its dropout study's best).
PAPER_BEST = {"lr": "0.001", "batch_size": "64", "dropout": f"{paper.GLOVE_DROPOUT_BEST[0]:g}", "arch": "resnet10_v1"}
NFRAMES_BEST = "7"  # the paper's best N; only the paper profile has it
_BUILT_IN = {"lr", "epochs", "batch_size", "dropout", "nframes", "arch", "optimized", "best", "search"}


@dataclass(frozen=True)
class Claim:
    """A planned comparison of value ``a`` against value ``b`` of ``study`` (``a`` claimed better
    when ``directed``); ``paper_diff`` is the paper's own a - b (a fraction) where it gives one."""

    study: str
    comparison: str
    a: str
    b: str
    directed: bool = True
    paper_diff: float | None = None
    metric_b: str = "test_top1"  # cluster's claim compares two metrics of the same cell


@dataclass(frozen=True)
class Finding:
    study: str
    comparison: str
    cells: str  # "62.1 ±3.2 vs 50.4 ±2.1", or a paired difference
    test: Test
    p_holm: float  # Holm-adjusted over the study's family: resolved when <= 0.05
    family: int
    directed: bool
    synthetic: bool
    effect: float | None  # the difference the repeat count is for
    effect_source: str  # "paper" or "observed"
    needed: int | None  # repeats for 80% power at ``effect``; None when resolved or undefined
    # A raced sweep (--repeats auto): judged by the sequential rule, with its racing's stop.
    raced: Raced | None = None

    @property
    def difference(self) -> float:
        return self.test.diff

    @property
    def resolved(self) -> bool:
        return self.raced.resolved if self.raced is not None else is_resolved(self.p_holm)

    @property
    def outcome(self) -> str:
        """``supported``, ``contradicted`` or ``not resolved``; ``differs`` for an undirected one."""
        if self.raced is not None:
            return verdict(0.0 if self.raced.resolved else 1.0, self.test.diff, self.directed)
        return verdict(self.p_holm, self.test.diff, self.directed)

    @property
    def verdict(self) -> str:
        t = self.test
        how = "paired" if t.paired else "Welch"
        ci = f" [{fmt_pct(t.lo, signed=True)}, {fmt_pct(t.hi, signed=True)}]" if math.isfinite(t.lo) else ""
        p = f", p_Holm {self.p_holm:.3f}" if math.isfinite(self.p_holm) else ", no test (one repeat)"
        if self.raced is not None:
            p = f", sequential rule; {self.raced.repeats} repeats, stopped: {self.raced.stop}"
            if not self.raced.closed:
                p += " (interim: the race was interrupted)"
        text = f"{self.outcome}: {fmt_pct(t.diff, signed=True)}{ci}, {how}{p}"
        if self.outcome == "contradicted" and self.synthetic:
            text += f"; {SYNTHETIC_NOTE}"
        if not self.resolved and self.needed is not None:
            more = f"more than {MAX_REPEATS}" if self.needed > MAX_REPEATS else f"about {self.needed}"
            text += (
                f"; {more} repeats for {POWER:.0%} power at the {self.effect_source} "
                f"{fmt_pct(self.effect, signed=True)}"
            )
        return text

    def row(self) -> tuple[str, str, str, str]:
        return (self.study, self.comparison, self.cells, self.verdict)

    def data(self) -> dict:
        """The CSV row: every number behind the verdict."""
        t = self.test
        return {
            "study": self.study,
            "comparison": self.comparison,
            "claim": "a > b" if self.directed else "reference, two-sided",
            "paired": t.paired,
            "n": t.n,
            "difference": t.diff,
            "ci_low": t.lo,
            "ci_high": t.hi,
            "p": t.p,
            "p_holm": self.p_holm,
            "family": self.family,
            "resolved": self.resolved,
            "outcome": self.outcome,
            "effect_for_power": self.effect,
            "effect_source": self.effect_source,
            "repeats_needed": self.needed,
            "rule": "sequential" if self.raced is not None else "fixed",
            "repeats": self.raced.repeats if self.raced is not None else t.n,
            "stopped": self.raced.stop if self.raced is not None else None,
        }


@dataclass(frozen=True)
class Raced:
    """A raced comparison: resolved by the sequential rule (``reports/sequential.py``: looks
    after every repeat from the first pass on, O'Brien-Fleming spending, the last look closing
    out the level left once the race has ended, Holm over the family), the repeats its looks
    used, and why the racing stopped adding repeats to it."""

    resolved: bool
    repeats: int
    stop: str
    closed: bool = True  # the race ended: the last look spent the level left; False: interim


ENDED = ("budget", "done")  # racing.json's ends after which no comparison gets more repeats


def glove_findings(
    groups: dict, synthetic: bool = False, references: dict[str, str] | None = None, racing: dict | None = None
) -> list[Finding]:
    """Every grid study's verdicts from ``collect``'s (study, value, epoch) groups.  ``references``:
    a user study's reference value (its file's first grid point), by study name.  ``racing``: a
    raced sweep's ``racing.json`` (``orchestrator/sweep.py``): its comparisons are judged by the
    sequential rule its racing stopped by, and each row says its repeats and why it stopped."""
    finals = finals_of(groups)
    out: list[Finding] = []
    for family in claims(finals, references or {}).values():
        found = _judge(family, finals, synthetic)
        out += _raced(found, family, finals, racing) if racing is not None else found
    return out


NOT_RUN = "not run: budget"  # racing.json's stop of a comparison the budget did not reach
NOT_RUN_CELLS = "no trial ran"


def unreached(findings: list[Finding], racing: dict | None) -> list[dict]:
    """A raced sweep's comparisons that have no row because none of their trials ran (the budget
    ended before their first pass): each as ``Finding.data``'s CSV row, numbers empty, so the
    table lists every claim the sweep planned."""
    if not racing:
        return []
    have = {(f.study, f.comparison) for f in findings}
    return [
        {
            "study": s["study"],
            "comparison": s["comparison"],
            "resolved": False,
            "outcome": "not resolved",
            "rule": "sequential",
            "repeats": 0,
            "stopped": NOT_RUN,
        }
        for s in racing.get("stops", [])
        if s["reason"] == NOT_RUN and (s["study"], s["comparison"]) not in have
    ]


def _raced(found: list[Finding], family: list[Claim], finals: dict, racing: dict) -> list[Finding]:
    """The family's findings judged by the sequential rule on its pairs in repeat (seed) order."""
    from dataclasses import replace

    import numpy as np

    from tactile_tune.reports import sequential

    n_min, n_max = int(racing["n_min"]), int(racing["n_max"])
    pairs = [_pairs(c, finals) for c in family]
    paired = all(f.test.paired for f in found)
    n = np.array([min(len(p), n_max) for p in pairs])
    width = max(1, int(n.max(initial=0)))
    a, b = np.full((len(family), width), np.nan), np.full((len(family), width), np.nan)
    for i, p in enumerate(pairs):
        if n[i]:
            a[i, : n[i]], b[i, : n[i]] = np.array(p[: n[i]]).T
    # A race that has ended closes out each comparison at its last look; one that was
    # interrupted (or whose end is unknown) is an interim analysis: it may still get repeats.
    closed = racing.get("end") in ENDED
    done = sequential.resolved(a, b, paired, n=n, n_min=n_min, n_max=n_max, final=closed)
    stops = {(s["study"], s["comparison"]): s["reason"] for s in racing.get("stops", [])}
    return [
        replace(f, raced=Raced(bool(d), int(k), stops.get((f.study, f.comparison), "?"), closed))
        for f, d, k in zip(found, done, n)
    ]


def _pairs(c: Claim, finals: dict) -> list[tuple[float, float]]:
    """The claim's (a, b) values in seed order: per seed where both cells name each repeat's
    seed, else each cell's values in their order (the racing's looks, repeat by repeat)."""
    cands = finals[c.study if c.study != "cluster" else "nframes"]
    ga, gb = cands[c.a], cands[c.b]
    metric_a = "test_cluster_top1" if c.study == "cluster" else "test_top1"
    pa, pb = _by_seed(ga, metric_a), _by_seed(gb, c.metric_b)
    if pa is not None and pb is not None:
        return [(pa[s], pb[s]) for s in sorted(pa.keys() & pb.keys())]
    xs, ys = [v for v in ga[metric_a] if v is not None], [v for v in gb[c.metric_b] if v is not None]
    return list(zip(xs, ys))


def claims(finals: dict, references: dict[str, str]) -> dict[str, list[Claim]]:
    """Each study's family of planned comparisons, from the values the sweep has."""
    out: dict[str, list[Claim]] = {}
    nf = finals.get("nframes", {})
    if "1" in nf:
        fam = [Claim("nframes", f"N={v} vs N=1", v, "1") for v in _numeric(nf) if v != "1"]
        if NFRAMES_BEST in nf:
            fam += [
                Claim("nframes", f"N={NFRAMES_BEST} vs N={v}", NFRAMES_BEST, v)
                for v in _numeric(nf)
                if v not in ("1", NFRAMES_BEST)
            ]
        out["nframes"] = fam
    for study, best in PAPER_BEST.items():
        cands = finals.get(study, {})
        if best in cands and len(cands) > 1:
            out[study] = [
                Claim(study, f"{_label(study, best)} vs {_label(study, v)}", best, v, paper_diff=_paper_diff(study, v))
                for v in _ordered(cands)
                if v != best
            ]
    ep = finals.get("epochs", {})
    if len(ep) > 1:
        top = _numeric(ep)[-1]
        out["epochs"] = [Claim("epochs", f"epoch {top} vs epoch {v}", top, v) for v in _numeric(ep) if v != top]
    opt = finals.get("optimized", {})
    if "after" in opt and "before" in opt:
        gain = paper.GLOVE_TABLE_1["after"][0] - paper.GLOVE_TABLE_1["before"][0]
        out["optimized"] = [Claim("optimized", "after vs before", "after", "before", paper_diff=gain / 100)]
    cluster = [v for v in _numeric(nf) if int(v) >= 2]
    if cluster:
        out["cluster"] = [Claim("cluster", f"N={v}: cluster − random, paired", v, v) for v in cluster]
    for study, cands in finals.items():
        if study in _BUILT_IN or len(cands) < 2:
            continue
        ref = references.get(study)
        ref = ref if ref in cands else _ordered(cands)[0]
        others = [v for v in _ordered(cands) if v != ref]
        out[study] = [Claim(study, f"{v} vs {ref} (reference)", v, ref, directed=False) for v in others]
    return out


def _paper_diff(study: str, other: str) -> float | None:
    """The paper's own top-1 difference where its tables give one: Table 2 for the architectures."""
    row = paper.glove_table_2(other) if study == "arch" else None
    if row is not None:
        return (paper.GLOVE_TABLE_2["resnet10_v1"][0] - row[0]) / 100
    return None


def _judge(family: list[Claim], finals: dict, synthetic: bool) -> list[Finding]:
    tests, cells = [], []
    for c in family:
        cands = finals[c.study if c.study != "cluster" else "nframes"]
        ga, gb = cands[c.a], cands[c.b]
        metric_a = "test_cluster_top1" if c.study == "cluster" else "test_top1"
        tests.append(_test(ga, gb, metric_a, c.metric_b))
        if c.study == "cluster":
            cells.append(fmt_short(summarize(_diffs(ga, metric_a, c.metric_b)), signed=True, mark_single=False))
        else:
            cells.append(" vs ".join(fmt_short(summarize(g["test_top1"]), mark_single=False) for g in (ga, gb)))
    adjusted = holm_adjusted([t.p for t in tests])
    out = []
    for c, t, cell, p in zip(family, tests, cells, adjusted):
        effect, source = (c.paper_diff, "paper's") if c.paper_diff is not None else (t.diff, "observed")
        f = Finding(c.study, c.comparison, cell, t, float(p), len(family), c.directed, synthetic, None, source, None)
        if not f.resolved:
            n = repeats_for_power(effect, t.sd, t.paired, family=len(family)) if math.isfinite(effect) else None
            f = Finding(c.study, c.comparison, cell, t, float(p), len(family), c.directed, synthetic, effect, source, n)
        out.append(f)
    return out


def _test(ga: dict, gb: dict, metric_a: str, metric_b: str) -> Test:
    """Paired by seed where both cells name each repeat's seed (every grid study does), else Welch's."""
    pa, pb = _by_seed(ga, metric_a), _by_seed(gb, metric_b)
    if pa is not None and pb is not None and pa.keys() & pb.keys():
        return compare_paired([(pa[s], pb[s]) for s in sorted(pa.keys() & pb.keys())])
    return compare_unpaired(ga[metric_a], gb[metric_b])


def _by_seed(g: dict, metric: str) -> dict | None:
    seeds = g.get("seed", [])
    if len(seeds) != len(g[metric]) or any(s is None for s in seeds) or len(set(seeds)) != len(seeds):
        return None
    return {s: v for s, v in zip(seeds, g[metric]) if v is not None}


def _diffs(g: dict, a: str, b: str) -> list[float]:
    return [x - y for x, y in zip(g[a], g[b]) if x is not None and y is not None]


def finals_of(groups: dict) -> dict[str, dict[str, dict]]:
    """study -> value -> the metric lists at that value's last epoch read; the epochs study, read
    off one run at several epochs, keyed by the epoch."""
    last: dict[tuple[str, str], int] = {}
    out: dict[str, dict[str, dict]] = {}
    for study, value, epoch in groups:
        if study == "epochs":
            out.setdefault("epochs", {})[str(epoch)] = groups[(study, value, epoch)]
            continue
        last[(study, value)] = max(epoch, last.get((study, value), epoch))
    for (study, value), epoch in last.items():
        out.setdefault(study, {})[value] = groups[(study, value, epoch)]
    return out


def _numeric(values) -> list[str]:
    return sorted(values, key=float)


def _ordered(values) -> list[str]:
    return sorted(values, key=value_order)


def _label(study: str, value: str) -> str:
    return {"lr": "lr ", "batch_size": "batch ", "dropout": "p "}.get(study, "") + value
