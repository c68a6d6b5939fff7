"""Mean, std and a 95% confidence interval over repeats, splits or runs; the tests of a difference,
Holm's correction within a family, the repeats a given power needs, and the bootstrap over class
splits that the nshot efficiency factors' intervals are drawn from."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats


def summarize(values) -> dict[str, float]:
    """``n``, ``mean``, ``std`` (ddof=1) and the 95% CI half-width of the mean.

    The CI uses Student's t with n-1 degrees of freedom, which is right for the
    paper's 10 repeats (the normal 1.96 would be 12% too narrow there).  With
    one value, std and CI are NaN: one repeat says nothing about spread.
    """
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    n = len(v)
    if n == 0:
        return {"n": 0, "mean": math.nan, "std": math.nan, "ci95": math.nan}
    if n == 1:
        return {"n": 1, "mean": float(v[0]), "std": math.nan, "ci95": math.nan}
    std = float(v.std(ddof=1))
    return {"n": n, "mean": float(v.mean()), "std": std, "ci95": float(stats.t.ppf(0.975, n - 1) * std / math.sqrt(n))}


def fmt_pct(x: float | None, scale: float = 100.0, signed: bool = False) -> str:
    """``80.1`` (``+2.3`` when ``signed``): a fraction in percent, one decimal; ``—`` when missing.

    Every cell below builds on it, so all tables round the same way.
    """
    if x is None:
        return "—"
    return f"{x * scale:+.1f}" if signed else f"{x * scale:.1f}"


def fmt_cell(s: dict[str, float], scale: float = 100.0, spread: bool = True) -> str:
    """``80.1 ± 1.2 [78.9, 81.3]`` in percent: mean ± std [95% CI]; ``80.1 [78.9, 81.3]``
    without ``spread`` (``compare``'s narrow column).  One value has no CI: ``80.1 (n=1)``."""
    if s["n"] == 0:
        return "—"
    if s["n"] < 2:
        return f"{fmt_pct(s['mean'], scale)} (n=1)"
    m, sd, ci = (s[k] * scale for k in ("mean", "std", "ci95"))
    return f"{m:.1f}{f' ± {sd:.1f}' if spread else ''} [{m - ci:.1f}, {m + ci:.1f}]"


def fmt_short(s: dict[str, float], scale: float = 100.0, signed: bool = False, mark_single: bool = True) -> str:
    """``80.1 ±1.2`` (the CI half-width), for narrow tables and sentences.

    One value reads ``80.1 (n=1)``, or a bare ``80.1`` without ``mark_single`` (a finding's
    cell, whose verdict already says that one repeat resolves nothing).
    """
    if s["n"] == 0:
        return "—"
    mean = fmt_pct(s["mean"], scale, signed)
    if s["n"] < 2:
        return f"{mean} (n=1)" if mark_single else mean
    return f"{mean} ±{fmt_pct(s['ci95'], scale)}"


# -- tests of a difference, Holm's correction, repeats for a given power ------------------------
# One rule for every findings table (glove findings, nshot methods, compare): a difference is
# *resolved* when its test rejects "no difference" at ALPHA after Holm's correction over the
# family it belongs to.  docs/reports.md says which comparisons are paired, and why.

ALPHA = 0.05
POWER = 0.80
MAX_REPEATS = 1000  # beyond this the answer is "more than 1000"


@dataclass(frozen=True)
class Test:
    """One comparison, first minus second: the difference of means, its 95% interval (unadjusted),
    the two-sided p-value, the repeats (or pairs) it used, whether it was paired, and the spread
    the test rests on (the sd of the paired differences, or the two samples' root mean variance)."""

    diff: float
    lo: float
    hi: float
    p: float
    n: int
    paired: bool
    sd: float

    @property
    def defined(self) -> bool:
        return math.isfinite(self.p)


def t_tests(a, b, paired: bool, interval: bool = True):
    """Vectorised over leading axes: ``a`` and ``b`` are (..., R) arrays of R repeats; paired pairs
    ``a[..., r]`` with ``b[..., r]``.  Returns (diff, lo, hi, p, sd) arrays over the leading axes;
    lo and hi are None without ``interval`` (the simulations need only p, at half the cost).

    Paired: Student's t on the per-repeat differences (``scipy.stats.ttest_rel``).  Unpaired:
    Welch's t (``ttest_ind(equal_var=False)``), which does not assume equal spreads.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        if paired:
            res = stats.ttest_rel(a, b, axis=-1)
            sd = (a - b).std(axis=-1, ddof=1)
        else:
            res = stats.ttest_ind(a, b, axis=-1, equal_var=False)
            sd = np.sqrt((a.var(axis=-1, ddof=1) + b.var(axis=-1, ddof=1)) / 2)
        ci = res.confidence_interval(1 - ALPHA) if interval else None
    diff = a.mean(axis=-1) - b.mean(axis=-1)
    return diff, ci.low if ci else None, ci.high if ci else None, res.pvalue, sd


def resolved(a, b, paired: bool) -> np.ndarray:
    """The rule, vectorised: ``a`` and ``b`` are (..., m, R) arrays, a family of m comparisons of R
    repeats each along the last two axes; which of the m are resolved.  The findings and the
    calibration in ``tests/reports/test_calibration.py`` both decide through it."""
    return holm(t_tests(a, b, paired, interval=False)[3])


def is_resolved(p_holm: float) -> bool:
    """A comparison is resolved when its Holm-adjusted p is at most ALPHA (NaN: undefined, never)."""
    return math.isfinite(p_holm) and p_holm <= ALPHA


def verdict(p_holm: float, diff: float, directed: bool) -> str:
    """What a findings row says: ``supported`` or ``contradicted`` (resolved in the claim's
    direction, first minus second > 0, or the other way), ``differs`` (resolved, no claimed
    direction) or ``not resolved``."""
    if not is_resolved(p_holm):
        return "not resolved"
    if not directed:
        return "differs"
    return "supported" if diff > 0 else "contradicted"


def family_resolved(tests: list[Test]) -> list[bool]:
    """Which of one family's comparisons are resolved: Holm's correction over their p-values."""
    return [bool(x) for x in holm([t.p for t in tests])] if tests else []


def _clean(xs) -> list[float]:
    return [float(x) for x in xs if x is not None and math.isfinite(x)]


def compare_unpaired(a, b) -> Test:
    """Welch's test of mean(a) - mean(b); undefined (NaN p) with fewer than 2 values on a side."""
    a, b = _clean(a), _clean(b)
    n = min(len(a), len(b))
    if n < 2:
        d = (np.mean(a) - np.mean(b)) if a and b else math.nan
        return Test(float(d), math.nan, math.nan, math.nan, n, False, math.nan)
    d, lo, hi, p, sd = (float(x) for x in t_tests(a, b, paired=False))
    return Test(d, lo, hi, p, n, False, sd)


def compare_paired(pairs) -> Test:
    """The paired test of (a, b) pairs (a pair with a missing side is left out)."""
    pairs = [(x, y) for x, y in pairs if _clean([x]) and _clean([y])]
    if len(pairs) < 2:
        d = float(np.mean([x - y for x, y in pairs])) if pairs else math.nan
        return Test(d, math.nan, math.nan, math.nan, len(pairs), True, math.nan)
    a, b = np.array(pairs, dtype=float).T
    d, lo, hi, p, sd = (float(x) for x in t_tests(a, b, paired=True))
    if not math.isfinite(p):  # identical differences: no spread, so the sign is certain
        p = 0.0 if d != 0 else 1.0
        lo = hi = d
    return Test(d, lo, hi, p, len(pairs), True, sd)


def compare_summaries(sa: dict, sb: dict) -> Test:
    """Welch's test of two ``summarize`` results (``compare``: two sweeps share no pairs)."""
    if sa["n"] < 2 or sb["n"] < 2 or not all(math.isfinite(s["std"]) for s in (sa, sb)):
        return Test(sa["mean"] - sb["mean"], math.nan, math.nan, math.nan, min(sa["n"], sb["n"]), False, math.nan)
    res = stats.ttest_ind_from_stats(sa["mean"], sa["std"], sa["n"], sb["mean"], sb["std"], sb["n"], equal_var=False)
    va, vb = sa["std"] ** 2 / sa["n"], sb["std"] ** 2 / sb["n"]
    # The Welch-Satterthwaite df and interval: ttest_ind_from_stats gives no confidence_interval.
    df = (va + vb) ** 2 / (va**2 / (sa["n"] - 1) + vb**2 / (sb["n"] - 1)) if va + vb > 0 else math.inf
    half = stats.t.ppf(1 - ALPHA / 2, df) * math.sqrt(va + vb)
    d = sa["mean"] - sb["mean"]
    p = float(res.pvalue) if math.isfinite(res.pvalue) else (0.0 if d != 0 else 1.0)
    sd = math.sqrt((sa["std"] ** 2 + sb["std"] ** 2) / 2)
    return Test(d, d - half, d + half, p, min(sa["n"], sb["n"]), False, sd)


def holm(pvalues, alpha: float = ALPHA) -> np.ndarray:
    """Holm's step-down correction along the last axis: which hypotheses are rejected with the
    family-wise error rate at most ``alpha``.  NaN p-values (undefined tests) are never rejected,
    but count in the family size (they were planned comparisons).

    Sort the m p-values; reject the i-th smallest (i = 0..m-1) while p_(i) <= alpha / (m - i),
    and stop at the first that is not.  (scipy.stats.false_discovery_control is Benjamini-
    Hochberg, which controls the false discovery rate, not the family-wise rate; statsmodels'
    multipletests is not a dependency.)
    """
    p = np.asarray(pvalues, dtype=float)
    m = p.shape[-1]
    if m == 0:
        return np.zeros(p.shape, dtype=bool)
    order = np.argsort(np.where(np.isnan(p), np.inf, p), axis=-1)
    ps = np.take_along_axis(p, order, axis=-1)
    ok = ps <= alpha / (m - np.arange(m))  # NaN compares False
    passed = np.cumprod(ok, axis=-1).astype(bool)  # step-down: only up to the first failure
    out = np.zeros(p.shape, dtype=bool)
    np.put_along_axis(out, order, passed, axis=-1)
    return out


def holm_adjusted(pvalues) -> np.ndarray:
    """Holm's adjusted p-values along the last axis: the i-th smallest becomes the running maximum
    of ``(m - j) p_(j)`` over j <= i, capped at 1.  A comparison is resolved by :func:`holm` exactly
    when its adjusted p is at most alpha, so a table can print the one number that decides.  NaN
    stays NaN (and counts in m)."""
    p = np.asarray(pvalues, dtype=float)
    m = p.shape[-1]
    if m == 0:
        return p.copy()
    order = np.argsort(np.where(np.isnan(p), np.inf, p), axis=-1)
    ps = np.take_along_axis(p, order, axis=-1)
    scaled = np.minimum(1.0, (m - np.arange(m)) * np.where(np.isnan(ps), np.inf, ps))
    adj = np.maximum.accumulate(scaled, axis=-1)
    adj = np.where(np.isnan(ps), np.nan, adj)
    out = np.empty_like(adj)
    np.put_along_axis(out, order, adj, axis=-1)
    return out


def power(n: int, effect: float, sd: float, paired: bool, alpha: float = ALPHA) -> float:
    """The power of the two-sided test at level ``alpha`` with n repeats per side (or n pairs) for
    a true difference ``effect``; ``sd`` the sd of the paired differences, or of one side (both
    sides taken equally spread).  Noncentral t; Welch's df with equal spreads is 2(n-1)."""
    if n < 2:
        return 0.0
    if sd == 0:
        return 1.0
    df = n - 1 if paired else 2 * (n - 1)
    ncp = abs(effect) / (sd * math.sqrt(1 / n if paired else 2 / n))
    crit = stats.t.ppf(1 - alpha / 2, df)
    upper, lower = float(stats.nct.sf(crit, df, ncp)), float(stats.nct.cdf(-crit, df, ncp))
    # scipy's noncentral t returns NaN far in its tails (e.g. df 9, ncp 7.5, at -3.0, where it is
    # about 1e-19); the normal limit is right there
    upper = upper if math.isfinite(upper) else float(stats.norm.sf(crit - ncp))
    lower = lower if math.isfinite(lower) else float(stats.norm.cdf(-crit - ncp))
    return upper + lower


def repeats_for_power(
    effect: float, sd: float, paired: bool, family: int = 1, target: float = POWER, alpha: float = ALPHA
) -> int | None:
    """The fewest repeats at which one comparison of a family of ``family`` reaches ``target`` power
    for ``effect``: tested at alpha / family, the first step of Holm's, so the count holds whatever
    the other comparisons do.  None where effect or sd is undefined or the effect is 0;
    ``MAX_REPEATS + 1`` where no count up to the cap does."""
    if not (math.isfinite(effect) and math.isfinite(sd)) or effect == 0:
        return None
    level = alpha / max(family, 1)
    for n in range(2, MAX_REPEATS + 1):
        if power(n, effect, sd, paired, level) >= target:
            return n
    return MAX_REPEATS + 1


def bootstrap(statistic, n: int, resamples: int, seed: int) -> list:
    """``statistic(idx)`` for each of ``resamples`` draws of ``n`` indices with replacement,
    from a generator seeded with ``seed``: the same draws, so the same interval, every time.
    The units resampled are whatever ``idx`` indexes (nshot: the class splits)."""
    rng = np.random.default_rng(seed)
    return [statistic(idx) for idx in rng.integers(0, n, size=(resamples, n))]


def percentile_interval(values, level: float = 0.95) -> tuple[float, float]:
    """The bootstrap's percentile interval: the (1 - level) / 2 and (1 + level) / 2 quantiles of
    ``values`` (inverted CDF: values that occur; ``inf`` stays ``inf``)."""
    lo, hi = np.quantile(np.asarray(values, dtype=float), [(1 - level) / 2, (1 + level) / 2], method="inverted_cdf")
    return float(lo), float(hi)
