"""The material paper's tables and figures, from an nshot sweep's MLflow record:
Tables I and II, the sample-efficiency curve, the regularisation-strength plot
(Fig. 5) and the t-SNE (Fig. 6), all from the per-split artifacts."""

from __future__ import annotations

import csv
import json
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tactile_tune.reports import nshot_figures as figures
from tactile_tune.reports import paper
from tactile_tune.reports.document import Report, Section, Table, banner
from tactile_tune.reports.record import SweepRecord
from tactile_tune.reports.stats import (
    Test,
    bootstrap,
    compare_paired,
    fmt_cell,
    fmt_pct,
    holm_adjusted,
    is_resolved,
    percentile_interval,
    repeats_for_power,
    summarize,
    verdict,
)
from tactile_tune.tracking.store import TAG


def protocol_runs(rec: SweepRecord, study: str = "transfer") -> list:
    """The finished per-split trials of one study.

    ``transfer`` (Tables I and II, Figs. 5 and 6): a grid sweep's transfer trials (older records
    carry no study tag), or a search's confirmation trials. ``efficiency``: the sample-efficiency
    study's trials (section IV-D), which no search has.
    """
    tagged = [(r, r.data.tags.get(f"{TAG}study")) for r in rec.finished]
    if study == "transfer":
        want = ("best",) if rec.parent.data.tags.get(f"{TAG}search") else ("transfer", None)
        return [r for r, s in tagged if s in want]
    return [r for r, s in tagged if s == study]


def load_rows(rec: SweepRecord, study: str = "transfer") -> dict[int, tuple[str, list[tuple]]]:
    """split index -> (run id, rows of (kind, method, shots, run, s_factor, accuracy)), for one study."""
    out = {}
    for run in protocol_runs(rec, study):
        with rec.artifact(run, "accuracies.csv").open() as f:
            rows = [
                (r["kind"], r["method"], int(r["shots"]), int(r["run"]), float(r["s_factor"]), float(r["accuracy"]))
                for r in csv.DictReader(f)
            ]
        out[int(run.data.params["split"])] = (run.info.run_id, rows)
    return out


def table_one(splits: dict) -> list[dict]:
    """Per (method, n): the mean, std and 95% CI (Student t) over the S class splits' means.

    The splits are the independent draws: the R runs of one split share its knowledge network and
    its task classes, so ``1.96 std / sqrt(S R)`` over every task (the few-shot convention) would
    treat correlated runs as independent (at S = 100 about 2.5x too narrow).  ``tasks`` is S x R;
    ``sigmaR`` the std over a split's runs, averaged over splits."""
    per = defaultdict(lambda: defaultdict(list))
    for i, (_, rows) in splits.items():
        for kind, m, n, _, _, a in rows:
            if kind == "method":
                per[(m, n)][i].append(a)
    out = []
    for (m, n), by_split in per.items():
        s = summarize([float(np.mean(accs)) for accs in by_split.values()])
        sig = [float(np.std(accs, ddof=1)) for accs in by_split.values() if len(accs) > 1]  # one run: none
        out.append(
            {
                "method": m,
                "shots": n,
                "splits": s["n"],
                "tasks": sum(len(accs) for accs in by_split.values()),
                "mean": s["mean"],
                "std": s["std"],
                "ci95": s["ci95"],
                "sigmaR": float(np.mean(sig)) if sig else math.nan,
            }
        )
    return out


# -- Table I's method comparisons: the paper's best against each other method, paired per split ----

REFERENCE = "OL-mean"  # the paper's best method in Table I


@dataclass(frozen=True)
class MethodComparison:
    shots: int
    a: str
    b: str
    test: Test
    p_holm: float
    family: int
    directed: bool  # a is the paper's best: a claim; else a two-sided comparison with a reference
    needed: int | None  # splits for 80% power at the observed difference; None when resolved

    @property
    def resolved(self) -> bool:
        return is_resolved(self.p_holm)

    @property
    def outcome(self) -> str:
        return verdict(self.p_holm, self.test.diff, self.directed)


def method_comparisons(splits: dict, methods: list[str], shots: list[int]) -> list[MethodComparison]:
    """OL-mean (or, without it, the first method) against each other method at each n: the paired
    test of the per-split means (every method sees the same draws of a split), Holm over the whole
    table (one family: the transfer study's)."""
    ref = REFERENCE if REFERENCE in methods else methods[0]
    planned = [(n, m) for n in shots for m in methods if m != ref]
    tests = []
    for n, m in planned:
        ra, rb = split_means(splits, ref, n), split_means(splits, m, n)
        tests.append(compare_paired([(ra[i][0], rb[i][0]) for i in sorted(ra.keys() & rb.keys())]))
    out = []
    for (n, m), t, p in zip(planned, tests, holm_adjusted([t.p for t in tests])):
        resolved = math.isfinite(p) and p <= 0.05
        needed = None if resolved else repeats_for_power(t.diff, t.sd, True, family=len(planned))
        out.append(MethodComparison(n, ref, m, t, float(p), len(planned), ref == REFERENCE, needed))
    return out


def _comparisons_section(found: list[MethodComparison]) -> Section:
    rows, data = [], []
    for c in found:
        t = c.test
        ci = f" [{fmt_pct(t.lo, signed=True)}, {fmt_pct(t.hi, signed=True)}]" if math.isfinite(t.lo) else ""
        p = f"{c.p_holm:.3f}" if math.isfinite(c.p_holm) else "—"
        more = ""
        if c.needed is not None:
            more = f"; about {c.needed} splits for 80% power at the observed difference"
        rows.append([str(c.shots), f"{c.a} vs {c.b}", f"{fmt_pct(t.diff, signed=True)}{ci}", p, c.outcome + more])
        data.append(
            {
                "shots": c.shots,
                "a": c.a,
                "b": c.b,
                "splits": t.n,
                "difference": t.diff,
                "ci_low": t.lo,
                "ci_high": t.hi,
                "p": t.p,
                "p_holm": c.p_holm,
                "family": c.family,
                "resolved": c.resolved,
                "outcome": c.outcome,
                "splits_needed": c.needed,
            }
        )
    ref = found[0].a
    claim = (
        "the paper's claim that OL-mean beats each other method"
        if found[0].directed
        else f"each method against {ref} (no OL-mean in this sweep), two-sided"
    )
    return Section(
        "Table I: which method differences are resolved",
        [
            f"Tested: {claim}, at each n. Each split gives one pair (the two methods' means over its "
            f"runs; every method sees the same draws of a split), and the difference is the paired t-test "
            f"over the splits, Holm-adjusted over all {found[0].family} comparisons of the table. Supported: "
            f"resolved in the paper's direction (p_Holm <= 0.05); contradicted: resolved the other way."
        ],
        [Table("table1_tests", ["n", "comparison", "difference, % [95% CI]", "p_Holm", "verdict"], rows, data=data)],
    )


def split_means(splits: dict, method: str, n: int) -> dict[int, tuple[float, float]]:
    out = {}
    for i, (_, rows) in splits.items():
        accs = [a for kind, m, k, _, _, a in rows if kind == "method" and m == method and k == n]
        if accs:
            out[i] = (float(np.mean(accs)), float(np.std(accs, ddof=1)) if len(accs) > 1 else math.nan)
    return out


# -- sample efficiency (section IV-D) ----------------------------------------------------------

BOOTSTRAP = 2000  # resamples of the splits for a factor's interval
BOOTSTRAP_SEED = 0
# Fewer splits than this give a bootstrap with a handful of distinct means (2 splits: 3), not an
# interval: the factor is then shown without one.
MIN_BOOTSTRAP_SPLITS = 5
EFFICIENCY_METHODS = ("OL-mean", "NK")


def crossing(curve: dict[int, float], target: float) -> tuple[float, str]:
    """The n at which ``curve`` (n -> accuracy) first reaches ``target``, interpolated linearly
    in log n between the grid's n, and what kind of number that is: ``("", n)`` exact,
    ``(">", n_max)`` never reached within the grid (a lower bound), ``("≤", n_min)`` reached at
    the grid's first n already (an upper bound).

    Log n, because accuracy against n is close to a straight line in log n over the grid
    (1, 2, 5, 10, 20, 40, 80: each step about doubles n); a straight line in n between 10 and
    20, or 40 and 80, puts the crossing later than such a curve does, by up to a factor of
    (lo + hi) / 2 / sqrt(lo * hi) (1.06 for a doubling), and so overstates NK's n."""
    ns = sorted(curve)
    if curve[ns[0]] >= target:
        return float(ns[0]), "≤"
    for lo, hi in zip(ns, ns[1:]):
        if curve[lo] < target <= curve[hi]:
            frac = (target - curve[lo]) / (curve[hi] - curve[lo])
            return float(lo * (hi / lo) ** frac), ""
    return float(ns[-1]), ">"


def _match_shot(k: int):
    """NK's n to reach OL-mean's k-shot accuracy, over k: the paper's 15x at k = 1."""

    def factor(ol: dict[int, float], nk: dict[int, float]) -> tuple[float, str] | None:
        if k not in ol:
            return None
        n, bound = crossing(nk, ol[k])
        return n / k, bound

    return factor


def _match_level(level: float):
    """NK's n over OL-mean's n, each where its curve first reaches ``level``: the paper's 5x at 90%."""

    def factor(ol: dict[int, float], nk: dict[int, float]) -> tuple[float, str] | None:
        n_ol, b_ol = crossing(ol, level)
        if b_ol == ">":  # OL-mean never reaches the level: no factor
            return None
        n_nk, b_nk = crossing(nk, level)
        if b_ol == "≤":  # OL-mean's n is an upper bound, so the ratio is a lower one
            return None if b_nk == "≤" else (n_nk / n_ol, ">" if b_nk == ">" else "≥")
        return n_nk / n_ol, b_nk

    return factor


FACTORS = {  # name -> (what it is, its definition, the paper's value)
    "1-shot": ("NK's n to reach OL-mean's 1-shot accuracy, over 1", _match_shot(1), paper.NSHOT_EFFICIENCY_1SHOT),
    "10-shot": ("NK's n to reach OL-mean's 10-shot accuracy, over 10", _match_shot(10), paper.NSHOT_EFFICIENCY_90),
    "90%": ("NK's n over OL-mean's n, each where it first reaches 90%", _match_level(0.9), paper.NSHOT_EFFICIENCY_90),
}


def split_curves(splits: dict, methods=EFFICIENCY_METHODS) -> tuple[list[int], dict[str, np.ndarray]]:
    """The n grid every split has for every method, and method -> (splits x n) mean accuracy over runs."""
    per = {m: defaultdict(lambda: defaultdict(list)) for m in methods}
    for i, (_, rows) in splits.items():
        for kind, m, n, _, _, a in rows:
            if kind == "method" and m in per:
                per[m][i][n].append(a)
    ids = sorted(i for i in splits if all(i in per[m] for m in methods))
    grids = [set(per[m][i]) for m in methods for i in ids]
    ns = sorted(set.intersection(*grids)) if grids else []
    return ns, {m: np.array([[np.mean(per[m][i][n]) for n in ns] for i in ids]) for m in methods}


@dataclass(frozen=True)
class Factor:
    """A sample-efficiency factor, with its 95% percentile interval over a bootstrap of the splits.

    ``bound`` says what ``value`` is: ``""`` an estimate, ``">"`` a lower bound (NK does not reach the
    target within the grid: ``value`` is n_max over the reference n), ``"≥"``/``"≤"`` a bound set by
    the grid's first n. ``lo``/``hi`` are ``inf`` where the resample's NK never reaches its target;
    ``undefined`` counts the resamples with no factor (OL-mean below the level)."""

    value: float
    bound: str
    lo: float
    hi: float
    ci_cap: float  # what the interval's ``inf`` bounds it by; NaN where that differs between resamples
    resamples: int
    undefined: int
    splits: int = 0  # how many splits the curves hold

    def text(self) -> str:
        def one(x: float, bound: str = "") -> str:
            if bound == ">":
                return f"> {x:.3g}x"
            if math.isinf(x):
                return "beyond the grid" if math.isnan(self.ci_cap) else f"> {self.ci_cap:.3g}x"
            return f"{bound + ' ' if bound else ''}{x:.3g}x"

        if self.resamples:
            ci = f"95% CI {one(self.lo)} to {one(self.hi)}"
        else:
            ci = f"{self.splits} split{'s' if self.splits != 1 else ''}: too few for an interval"
        if self.undefined:
            ci += f", {self.undefined} of {self.resamples} resamples without a factor"
        return f"{one(self.value, self.bound)} ({ci})"


def efficiency_factor(
    ns: list[int], curves: dict[str, np.ndarray], name: str, resamples: int = BOOTSTRAP, seed: int = BOOTSTRAP_SEED
) -> Factor | None:
    """Factor ``name`` (see ``FACTORS``) on the mean curves over splits, with its interval from
    ``resamples`` bootstrap draws of the splits (fixed ``seed``); None where it cannot be computed
    (its reference n is not in the grid, or OL-mean never reaches the level)."""
    _, fn, _ = FACTORS[name]
    ol, nk = curves["OL-mean"], curves["NK"]
    point = fn(dict(zip(ns, ol.mean(0))), dict(zip(ns, nk.mean(0))))
    if point is None:
        return None
    value, bound = point
    k = {"1-shot": 1, "10-shot": 10}.get(name)
    # Where NK never reaches the target, the factor is at least n_max over the reference n; for the
    # level's factor that n is OL-mean's, which varies across resamples, so the interval's bound does.
    ci_cap = ns[-1] / k if k else math.nan
    n_splits = ol.shape[0]
    if n_splits < MIN_BOOTSTRAP_SPLITS:
        return Factor(value, bound, math.nan, math.nan, ci_cap, 0, 0, n_splits)
    draws = bootstrap(
        lambda idx: fn(dict(zip(ns, ol[idx].mean(0))), dict(zip(ns, nk[idx].mean(0)))), n_splits, resamples, seed
    )
    vals = [math.inf if got[1] == ">" else got[0] for got in draws if got is not None]
    undefined = len(draws) - len(vals)
    if not vals:
        return Factor(value, bound, math.nan, math.nan, ci_cap, resamples, undefined, n_splits)
    lo, hi = percentile_interval(vals)
    return Factor(value, bound, lo, hi, ci_cap, resamples, undefined, n_splits)


def build(rec: SweepRecord, out: Path) -> tuple[Report, list[tuple]]:
    """Tables I and II, the sample-efficiency curve, Fig. 5 and Fig. 6 (images in ``out/images``)."""
    images = out / "images"
    images.mkdir(parents=True, exist_ok=True)
    report = Report(
        f"n-shot transfer: sweep {rec.name} ({rec.tag('profile')} profile)",
        banner(
            rec,
            "Each cell: mean ± std [95% CI, Student t] over the class splits' means (each split's "
            "mean over its runs), in %. The runs of one split share its knowledge network and task "
            "classes, so the splits, not the tasks, are the independent repeats.",
        ),
    )
    searched = _search_sections(rec, images)
    report.sections += searched
    splits, eff = load_rows(rec), load_rows(rec, "efficiency")
    if not splits and not eff:
        report.sections.append(Section("No results yet", ["No split of this sweep has finished."]))
        return report, []
    t1 = sorted(table_one(splits), key=lambda r: (r["shots"], r["method"]))
    if splits:
        methods = list(dict.fromkeys(r["method"] for r in t1))
        shots = sorted({r["shots"] for r in t1})
        cell = {(r["method"], r["shots"]): r for r in t1}
        ref = "OL-mean" if "OL-mean" in methods else methods[0]
        if searched:
            report.sections.append(_tuned(rec, cell, shots))
        table_ii, hard, easy = _table_ii(splits, cell, ref, shots)
        report.sections.append(_table_i(cell, methods, shots))
        if len(methods) > 1:
            report.sections.append(_comparisons_section(method_comparisons(splits, methods, shots)))
        report.sections.append(table_ii)
    report.sections.append(_efficiency(eff or splits, bool(eff), images / "accuracy_vs_n.png"))
    if splits:
        report.sections += _figures(rec, splits, ref, shots[0], hard, easy, images)
    summary = [(r["method"], str(r["shots"]), fmt_pct(r["mean"]), ci_cell(r["ci95"])) for r in t1]
    return report, summary


def ci_cell(ci95: float) -> str:
    """The console summary's ``±2.3``; a single split has no interval (not ``±nan``)."""
    return f"±{fmt_pct(ci95)}" if math.isfinite(ci95) else "— (1 split)"


def _figures(rec: SweepRecord, splits: dict, ref: str, n: int, hard: int, easy: int, images: Path) -> list[Section]:
    """Fig. 5 (where the runs scanned the strength or searched it) and Fig. 6."""
    strength = _strength(rec, splits, images / "regularisation_strength.png")
    panels = []
    for label, i in (("hardest", hard), ("easiest", easy)):
        run = next(r for r in rec.finished if r.info.run_id == splits[i][0])
        with np.load(rec.artifact(run, "task_features.npz"), allow_pickle=False) as z:
            panels.append((f"{label} split ({i})", z["features"], z["labels"], z["classes"]))
    figures.plot_tsne(panels, images / "tsne.png")
    tsne = Section(
        "t-SNE of the task features (paper Fig. 6)",
        [
            f"Features u of the knowledge-trained network for the task classes of the hardest (split {hard}) "
            f"and the easiest (split {easy}) split by {ref} at n={n}."
        ],
        images=[("tsne.png", "t-SNE of task-class features")],
    )
    return [*([strength] if strength else []), tsne]


def _search_sections(rec: SweepRecord, images: Path) -> list[Section]:
    from tactile_tune.reports.search import trials_section
    from tactile_tune.trials import INNER_SPLIT, INNER_VAL_CLASSES

    base = json.loads(rec.parent.data.tags.get(f"{TAG}search", "{}")).get("base", {})
    columns = (("val_acc", "val acc"), *((f"val_acc_{n}shot", f"val acc n={n}") for n in base.get("shots", [])))
    out = trials_section(
        rec,
        images,
        columns,
        f"Every trial fitted {base.get('method')} with its knobs on the same "
        f"{base.get('runs')} episodes of {INNER_VAL_CLASSES} inner-validation classes, drawn "
        f"from split {INNER_SPLIT}'s knowledge classes; val acc is the mean over the episodes "
        f"and n. No task class was used.",
    )
    return [out] if out is not None else []


def _tuned(rec: SweepRecord, cell: dict, shots: list[int]) -> Section:
    """The best knobs beside the defaults, on the held-out task classes of the splits."""
    from tactile_tune.search_spaces.nshot_search import TUNED
    from tactile_tune.trials import INNER_SPLIT, short_value

    runs = protocol_runs(rec)
    cfg = json.loads(runs[0].data.tags[f"{TAG}config"])
    method = cfg["methods"][0]
    knobs = cfg["tuned"][method]
    rows, data = [], []
    for label, what in (
        (method, "default"),
        (method + TUNED, ", ".join(f"{k}={short_value(v)}" for k, v in knobs.items())),
    ):
        rows.append([label, what, *(_cell(cell[(label, n)]) if (label, n) in cell else "—" for n in shots)])
        data += [{"method": label, "knobs": what, **cell[(label, n)]} for n in shots if (label, n) in cell]
    return Section(
        f"Search: {method}'s best knobs against its defaults",
        [
            f"The best trial's knobs (by val acc) and the method's defaults, each on the held-out task "
            f"classes of {len(runs)} class split(s) x {cfg['runs']} runs (the protocol). Only split "
            f"{INNER_SPLIT}'s task classes are strictly unseen by the search: the other splits' task "
            f"classes are among split {INNER_SPLIT}'s knowledge classes, which the search used."
        ],
        [Table("search_tuned", ["method", "knobs", *(f"n={n}" for n in shots)], rows, data=data)],
    )


def _cell(r: dict) -> str:
    """A ``table_one`` row as a cell: its splits are the summary's n."""
    return fmt_cell({**r, "n": r["splits"]})


def _table_i(cell: dict, methods: list[str], shots: list[int]) -> Section:
    rows = []
    for m in methods:
        cells = [_cell(cell[(m, n)]) if (m, n) in cell else "—" for n in shots]
        ref = paper.NSHOT_TABLE_I.get(m)
        rows.append([m, *cells, "/".join(map(str, ref)) if ref else "—"])
    return Section(
        "Table I: 6-way n-shot accuracy",
        [
            f"Splits per cell: {next(iter(cell.values()))['splits']}, "
            f"tasks {next(iter(cell.values()))['tasks']} (splits x runs). Mean ± std [95% CI] over the splits' means."
        ],
        [
            Table(
                "table1",
                ["method", *(f"n={n}" for n in shots), "paper n=1/5/10"],
                rows,
                data=[{k: v for k, v in r.items()} for r in cell.values()],
            )
        ],
    )


def table_two(splits: dict, cell: dict, ref: str, shots: list[int]) -> tuple[list[list[str]], list[dict], int, int]:
    """Table II's display rows and CSV rows, and the hardest and easiest split by ``ref`` at the
    smallest n. Rows: hard, easy and mean, each for ``ref`` and NK; per n, ours (mean and sigma_R)
    and the paper's at the same n and method, ``—`` where the paper has none."""
    first = split_means(splits, ref, shots[0])
    hard, easy = min(first, key=lambda i: first[i][0]), max(first, key=lambda i: first[i][0])
    methods = [ref, *(["NK"] if ref != "NK" and any(m == "NK" for m, _ in cell) else [])]
    per = {(m, n): split_means(splits, m, n) for m in methods for n in shots}
    rows, data = [], []
    for task, i in (("hard", hard), ("easy", easy), ("mean", None)):
        for m in methods:
            row = [task if i is None else f"{task} (split {i})", m]
            for n in shots:
                if i is None:
                    ours = (cell[(m, n)]["mean"], cell[(m, n)]["sigmaR"]) if (m, n) in cell else None
                else:
                    ours = per[(m, n)].get(i)
                theirs = paper.NSHOT_TABLE_II[task].get(m, {}).get(n)
                row += [
                    _with_sigma(*ours) if ours else "—",
                    f"{theirs[0]:.1f} ({theirs[1]:.1f})" if theirs else "—",
                ]
                data.append(
                    {
                        "task": task,
                        "split": "" if i is None else i,
                        "method": m,
                        "shots": n,
                        "mean": ours[0] if ours else math.nan,
                        "sigmaR": ours[1] if ours else math.nan,
                        "paper_acc": theirs[0] / 100 if theirs else math.nan,
                        "paper_sigmaR": theirs[1] / 100 if theirs else math.nan,
                    }
                )
            rows.append(row)
    return rows, data, hard, easy


def table_two_header(shots: list[int]) -> list[str]:
    return ["task", "method", *(h for n in shots for h in (f"n={n}", f"paper n={n}"))]


def _table_ii(splits, cell, ref: str, shots: list[int]) -> tuple[Section, int, int]:
    rows, data, hard, easy = table_two(splits, cell, ref, shots)
    methods = list(dict.fromkeys(r[1] for r in rows))
    section = Section(
        f"Table II: the hardest and the easiest split by {ref} at n={shots[0]}, {' and '.join(methods)}",
        [
            "Accuracy in %, with sigma_R (std over the runs within a split) in brackets; the mean row "
            "is over every split and run, its sigma_R averaged over splits. Beside each of ours, the "
            "paper's at the same n and method (its hardest and easiest of 100 splits, its data); — where "
            "the paper has none."
        ],
        [Table("table2", table_two_header(shots), rows, data=data)],
    )
    return section, hard, easy


def _with_sigma(mean: float, sigma: float) -> str:
    """``56.0 (5.5)`` in %: a mean with its sigma_R in brackets, ``—`` where one run has none."""
    return f"{fmt_pct(mean)} ({'—' if math.isnan(sigma) else fmt_pct(sigma)})"


def _efficiency(splits: dict, own: bool, path: Path) -> Section:
    """Section IV-D: OL-mean and NK against n, and the paper's two factors, from the efficiency
    study (``own``) or else from the transfer runs' n."""
    ns, curves = split_curves(splits)
    title = "Sample efficiency (paper section IV-D)"
    if not ns:
        return Section(title, ["The sample-efficiency study needs OL-mean and NK in the same sweep."])
    source = (
        f"the efficiency study ({len(curves['NK'])} class split(s), n in {_grid(ns)})"
        if own
        else f"the transfer runs' OL-mean and NK (no efficiency study in this sweep; n in {_grid(ns)})"
    )
    text = [
        f"From {source}. The paper compares OL-mean and NK for n = 1..{paper.NSHOT_EFFICIENCY_MAX_N}. "
        "Each factor is read off the mean curves over splits, interpolated linearly in log n between the grid's n; "
        f"its 95% interval is the percentile interval of {BOOTSTRAP} bootstrap resamples of the splits "
        f"(seed {BOOTSTRAP_SEED}), each with its curves and factor recomputed; with fewer than "
        f"{MIN_BOOTSTRAP_SPLITS} splits no interval is given. Where NK does not reach the "
        "target within the grid, the factor is given as a lower bound (> n_max over the reference n)."
    ]
    for name, (what, _, theirs) in FACTORS.items():
        f = efficiency_factor(ns, curves, name)
        if f is None:
            why = "OL-mean does not reach 90% within the grid" if name == "90%" else f"the grid has no n={name[:-5]}"
            got = f"not computed ({why})"
        else:
            got = f.text()
        text.append(f"{what}: {got}; the paper: about {theirs}x.")
    cell = {(r["method"], r["shots"]): r for r in table_one(splits)}
    figures.plot_curve(cell, EFFICIENCY_METHODS, ns, path)
    return Section(title, text, images=[(path.name, "OL-mean and NK accuracy against shots n, mean and 95% CI")])


def _grid(ns: list[int]) -> str:
    return f"{ns[0]}..{ns[-1]} ({len(ns)} values)" if len(ns) > 5 else "{" + ",".join(map(str, ns)) + "}"


def strength_points(splits: dict) -> tuple[dict[float, float], tuple[float, float] | None]:
    """Fig. 5's curve (factor over the computed s -> mean OL-mean accuracy) and OL's default strength
    from the knowledge-set search as (geometric-mean factor, mean accuracy), None where not recorded."""
    acc, default = defaultdict(list), []
    for _, rows in splits.values():
        for kind, _, _, _, f, a in rows:
            if kind == "s_factor":
                acc[f].append(a)
            elif kind == "s_default":
                default.append((f, a))
    curve = {f: float(np.mean(acc[f])) for f in sorted(acc)}
    if not default:
        return curve, None
    fs, accs = np.array(default).T
    return curve, (float(np.exp(np.log(fs).mean())), float(accs.mean()))


def _strength(rec: SweepRecord, splits: dict, path: Path) -> Section | None:
    curve, default = strength_points(splits)
    l2 = [r.data.metrics["knowledge_l2"] for r in protocol_runs(rec) if "knowledge_l2" in r.data.metrics]
    if not curve and not l2:
        return None
    text = []
    if curve:
        text.append(
            "OL-mean accuracy with its L2 strength scaled around the computed s = 1/(2 sigma^2) (red); "
            "the paper finds the computed s at the optimum."
        )
    if default:
        text.append(
            f"Green cross: OL's default strength from the knowledge-set search, at {default[0]:.3g}x the computed "
            f"s (geometric mean over splits and runs), OL-mean {fmt_pct(default[1])}% there (the paper's green cross)."
        )
    if l2:
        text.append(
            f"The knowledge-set search chose l2 = {_spread(l2)} over {len(l2)} split(s) (OL's default strength)."
        )
        picks = (l2_pick_resolved(run.data.metrics) for run in protocol_runs(rec))
        judged = [p for p in picks if p is not None]
        if judged:
            text.append(
                f"The pick beat every other value of the grid beyond the 95% intervals of their held-out "
                f"accuracies on {sum(judged)} of {len(judged)} split(s); elsewhere it is not resolved."
            )
    if not curve:
        return Section("Regularisation strength (paper Fig. 5)", text)
    figures.plot_strength(curve, default, path)
    return Section(
        "Regularisation strength (paper Fig. 5)",
        text,
        images=[(path.name, "OL-mean accuracy against the L2 strength")],
    )


def l2_pick_resolved(metrics: dict[str, float]) -> bool | None:
    """Whether a split's L2 search picked its value beyond doubt: its held-out accuracy above every
    other value's by more than the two 95% binomial half-widths added (a tie is not).  None for a
    run without the search's record (a fixed l2, or recorded before it was kept)."""
    accs = sorted((v for k, v in metrics.items() if k.startswith("l2search_acc_")), reverse=True)
    n = metrics.get("l2search_heldout", 0)
    if len(accs) < 2 or n <= 0:
        return None

    def half(p: float) -> float:
        return 1.96 * math.sqrt(p * (1 - p) / n)

    return all(accs[0] - a > half(accs[0]) + half(a) for a in accs[1:])


def _spread(xs: list[float]) -> str:
    lo, hi = min(xs), max(xs)
    return f"{lo:.3g}" if lo == hi else f"{float(np.median(xs)):.3g} (median; {lo:.3g} to {hi:.3g})"
