"""The verdict rule for a study whose repeats are added while a budget lasts (``--repeats auto``, ``--budget``).

Racing (``orchestrator/racing.py``) looks at a comparison after every repeat, from ``N_MIN`` (3) up to ``N_MAX``
(``--max-repeats``, 10), and stops adding repeats to it once it is resolved.  Testing each look
with the fixed rule of ``stats.resolved`` would spend the full 5% at every look, and the
family-wise error of "resolved at some look" grows with the looks (measured in
``tests/reports/test_sequential.py``).  This module is the rule that stays at 5%.

**One comparison: a group-sequential test with alpha spending.**  A level-``a`` test of one
comparison spends ``a * f(n / N_MAX)`` of its error by look n, with the Lan-DeMets O'Brien-Fleming
spending function ``f(t) = 2 - 2 Phi(z_{1 - a/2} / sqrt(t))`` (``spent``).  It spends almost nothing
at the first looks, where three or four repeats say little, and keeps the last look's level
close to ``a``, so a comparison that needs every repeat loses little power against a fixed design
of ``N_MAX`` repeats.  Look n rejects when the same t-test as ``stats`` (paired by seed, or
Welch's) on the first n repeats has ``p <= nominal_levels(a)[n]``.  Those nominal levels are read
off the test's own null distribution over the looks (``null_pvalues``: 300,000 simulated
comparisons with no difference, fixed seed): at each look, the level that lets exactly the
spending increment of them cross for the first time there.  For the paired test that law does not
depend on the spread, so the levels are exact up to Monte Carlo error (about 0.0004 on the 5%);
Welch's is simulated with equal spreads, and is approximate otherwise, as Welch's test itself is.
(The textbook shortcut, boundaries of the normal model matched on the p-value scale, is too
lenient with 2 to 9 degrees of freedom: the t statistics of successive looks agree less than
normal ones, and a single paired comparison resolved 5.7% of 20,000 null studies that way.)

The levels are fixed per n, whatever looks are actually taken: a look that is skipped (two repeats
finished together) can only lower the error, so the scheduler may look when it likes, and a
resumed run that recomputes the rule from the record makes the same decisions.

**A family: Holm's procedure with sequential tests (Maurer & Bretz 2013).**  Comparison i is
resolved by look n at local level ``a`` when its sequential test at level ``a`` has crossed at
some look up to n.  The least such ``a`` is a valid p-value for the comparison under optional
stopping (its null chance of being at most ``a`` is the sequential test's error, ``a``), so Holm's
step-down on these sequential p-values holds the family-wise error at ``ALPHA``: the first
comparison to resolve needs the level ``ALPHA / m``, and each resolved comparison hands its level
on to the open ones, also at the looks already taken (the boundaries are recomputed at the new
level, not the old ones re-used).  That needs the boundaries to widen as the level grows, at
every look, which ``tests/reports/test_sequential.py`` checks.  The sequential p-values only
fall as looks are added, so a resolved comparison stays resolved; and a comparison whose repeats
stop early keeps a sequential p-value at least as large as it would have had at ``N_MAX``, so
Holm's (monotone) step-down resolves nothing that the full design, every comparison run to
``N_MAX``, would not: the family-wise error of any stopping is at most the full design's.
In code, ``crossed`` has, for each comparison and each level ``ALPHA / j`` (j = 1..m), whether
that level's test has crossed, and ``holm_sequential`` turns it into the resolved set, without
computing the p-values themselves.

**Futility** (``futile``) and **the value of one more repeat** (``repeat_value``) are for the
scheduler.  Neither changes which comparisons are resolved, so neither affects the error: a
comparison dropped as futile is simply never resolved.

Everything takes arrays of studies, like ``stats.resolved``, so the simulations stay vectorised.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy import stats as sps

from tactile_tune.reports.stats import ALPHA, POWER, t_tests

N_MIN = 3  # the repeats every value gets before any look (the budget's first pass)
N_MAX = 10  # --max-repeats' default, the paper's


def spent(t, level: float = ALPHA) -> np.ndarray:
    """The error the Lan-DeMets O'Brien-Fleming spending function has spent by information
    fraction ``t`` (repeats over the planned maximum): ``2 - 2 Phi(z_{1-level/2} / sqrt(t))``; all
    of ``level`` at t = 1.  Two-sided."""
    t = np.asarray(t, dtype=float)
    with np.errstate(divide="ignore"):
        return 2 * sps.norm.sf(sps.norm.isf(level / 2) / np.sqrt(t))


BOUNDARY_PATHS = 300_000  # simulated null studies the boundaries are read from
BOUNDARY_SEED = 20261224


@functools.cache
def null_pvalues(paired: bool, n_min: int = N_MIN, n_max: int = N_MAX) -> np.ndarray:
    """(BOUNDARY_PATHS, looks): the look p-values (``look_pvalues``) of simulated comparisons with
    no true difference, from a fixed seed, so that every process reads the same boundaries.  The
    paired test's null law does not depend on the spread, so one simulation serves every study;
    Welch's is simulated with equal spreads on both sides."""
    rng = np.random.default_rng(BOUNDARY_SEED)
    a = rng.standard_normal((BOUNDARY_PATHS, n_max))
    b = np.zeros_like(a) if paired else rng.standard_normal((BOUNDARY_PATHS, n_max))
    out = look_pvalues(a, b, paired, n_min)
    out.flags.writeable = False  # cached: shared by every caller
    return out


@functools.cache
def nominal_levels(level: float, paired: bool, n_min: int = N_MIN, n_max: int = N_MAX) -> np.ndarray:
    """The nominal p-value each look n = n_min..n_max must reach, for the sequential test of one
    comparison at ``level`` with a look after every repeat.

    Look by look, among the simulated null comparisons (``null_pvalues``) that have not crossed
    yet, the boundary is the largest p-value that lets at most the spending function's increment
    of all of them cross there for the first time (none, where the increment is under one path).
    At level 0.05 with the defaults they run from about 3e-4 at 3 repeats to about 0.03 at 10."""
    p = null_pvalues(paired, n_min, n_max)
    looks = np.arange(n_min, n_max + 1)
    allowed = np.floor(np.diff(spent(looks / n_max, level), prepend=0.0) * len(p)).astype(int)
    out = np.zeros(len(looks))
    inside = np.ones(len(p), dtype=bool)
    for k, q in enumerate(allowed):
        if q > 0:
            out[k] = np.partition(p[inside, k], q - 1)[q - 1]
            inside &= ~(p[:, k] <= out[k])
    out.flags.writeable = False
    return out


def level_table(m: int, paired: bool, n_min: int = N_MIN, n_max: int = N_MAX) -> np.ndarray:
    """(m, looks): row j - 1 is ``nominal_levels(ALPHA / j)``, the levels Holm's procedure can give a
    comparison of a family of m."""
    return np.stack([nominal_levels(ALPHA / j, paired, n_min, n_max) for j in range(1, m + 1)])


def look_pvalues(a, b, paired: bool, n_min: int = N_MIN) -> np.ndarray:
    """(..., looks): the p-value of ``stats.t_tests`` on the first n repeats, n = n_min..R, where
    ``a`` and ``b`` are (..., R) arrays of repeats 0..R-1 in repeat order (paired pairs ``a[..., r]``
    with ``b[..., r]``).  Repeat order, not the order trials finished in, so that a resumed run
    sees the same looks; a repeat that finished before a lower one counts once the gap is filled."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    out = [np.empty(np.broadcast_shapes(a.shape, b.shape)[:-1] + (0,))]  # no look before n_min repeats
    for n in range(n_min, a.shape[-1] + 1):
        diff, _, _, p, sd = t_tests(a[..., :n], b[..., :n], paired, interval=False)
        # no spread at all: the sign is certain, as in stats.compare_paired
        out.append(np.where(np.isnan(p) & (sd == 0), np.where(diff != 0, 0.0, 1.0), p)[..., None])
    return np.concatenate(out, -1)


def crossed(p, paired: bool, n_min: int = N_MIN, n_max: int = N_MAX) -> np.ndarray:
    """(..., m, m) bool from (..., m, looks) look p-values of a family of m comparisons (looks
    n = n_min, n_min + 1, ...; NaN where a look was not taken): entry [..., i, j - 1] says whether
    comparison i's sequential test at level ALPHA / j has crossed at some look so far."""
    p = np.asarray(p, dtype=float)
    m, looks = p.shape[-2], p.shape[-1]
    if looks > n_max - n_min + 1:
        raise ValueError(f"{looks} looks from {n_min} repeats go past the planned maximum of {n_max}")
    table = level_table(m, paired, n_min, n_max)[:, :looks]  # (m levels, looks)
    return (p[..., :, None, :] <= table).any(-1)  # NaN compares False: a look not taken never crosses


def holm_sequential(cross) -> np.ndarray:
    """Holm's step-down on the sequential p-values, from ``crossed``'s (..., m, m) table: which of
    the m comparisons are resolved.

    A comparison's sequential p-value is at most ALPHA / j exactly when its level-ALPHA / j test
    has crossed, so "the s-th smallest p-value is at most ALPHA / (m - s + 1)" reads "at least s
    comparisons have crossed at level ALPHA / (m - s + 1)".  Holm resolves r comparisons, r the
    length of the run of such s from 1; they are the ones crossed at level ALPHA / (m - r + 1)."""
    cross = np.asarray(cross, dtype=bool)
    m = cross.shape[-1]
    if m == 0:
        return np.zeros(cross.shape[:-1], dtype=bool)
    count = cross.sum(-2)  # (..., m): how many crossed at ALPHA / j, j = 1..m
    steps = count[..., ::-1] >= np.arange(1, m + 1)  # step s (from 1) at level ALPHA / (m - s + 1)
    r = np.cumprod(steps, -1).sum(-1)  # (...,) resolved count
    column = np.take_along_axis(
        cross, np.broadcast_to((m - np.maximum(r, 1))[..., None, None], cross.shape[:-1] + (1,)), -1
    )
    return column[..., 0] & (r > 0)[..., None]


def resolved(a, b, paired: bool, n=None, n_min: int = N_MIN, n_max: int = N_MAX) -> np.ndarray:
    """The rule, vectorised: ``a`` and ``b`` are (..., m, R) arrays, a family of m comparisons of up
    to R <= n_max repeats each, in repeat order; ``n`` (..., m), optional, the repeats
    each comparison has had (the rest of its row is ignored).  Which of the m are resolved, having
    looked after every repeat from n_min to each one's n."""
    p = look_pvalues(a, b, paired, n_min)
    if n is not None:
        taken = n_min + np.arange(p.shape[-1]) <= np.asarray(n)[..., None]
        p = np.where(taken, p, np.nan)
    return holm_sequential(crossed(p, paired, n_min, n_max))


# -- for the scheduler: futility and the value of one more repeat ------------------------------------


def _scale(paired):
    """The standard error of the difference is sd * sqrt(scale / n): 1 for pairs, 2 for two
    equally spread samples of n (stats.power's convention)."""
    return np.where(paired, 1.0, 2.0)


def _df(n, paired):
    return np.where(paired, n - 1.0, 2.0 * (n - 1.0))


def _levels(n, open_comparisons, paired: bool, n_min: int, n_max: int) -> np.ndarray:
    """The nominal level of the look after ``n`` repeats at Holm's level ALPHA / open_comparisons,
    elementwise; NaN for an n outside n_min..n_max."""
    n, j = np.broadcast_arrays(np.asarray(n, dtype=int), np.maximum(np.asarray(open_comparisons, dtype=int), 1))
    table = level_table(int(j.max(initial=1)), paired, n_min, n_max)
    inside = (n >= n_min) & (n <= n_max)
    return np.where(inside, table[j - 1, np.clip(n - n_min, 0, n_max - n_min)], np.nan)


def final_power(effect, sd, paired, open_comparisons=1, n_max: int = N_MAX, n_min: int = N_MIN) -> np.ndarray:
    """The power of the rule's last look alone, at ``n_max`` repeats, for a true difference
    ``effect`` at spread ``sd`` (of the paired differences, or of one cell): ``stats.power``'s
    noncentral t, at the nominal level of the last look for Holm's level ALPHA / open_comparisons.
    The earlier looks can only add to it, so it is a lower bound on the rule's power: close for a
    family of one (simulated, unpaired at 1.5 seed sds: 0.84 here, 0.87 the rule's), looser in a
    large family, where Holm hands on the levels of the comparisons that resolve.  Vectorised."""
    effect, sd = np.broadcast_arrays(np.asarray(effect, dtype=float), np.asarray(sd, dtype=float))
    level = _levels(n_max, open_comparisons, paired, n_min, n_max)
    df = _df(n_max, paired)
    crit = sps.t.isf(level / 2, df)
    with np.errstate(divide="ignore", invalid="ignore"):
        ncp = np.abs(effect) / (sd * np.sqrt(_scale(paired) / n_max))
        out = sps.nct.sf(crit, df, ncp) + sps.nct.cdf(-crit, df, ncp)
        # scipy's noncentral t returns NaN for some large ncp; the normal limit is right there
        out = np.where(np.isnan(out), sps.norm.sf(crit - ncp) + sps.norm.cdf(-crit - ncp), out)
    return np.where(sd == 0, np.where(effect == 0, level, 1.0), out)


def futile(effect, sd, paired, open_comparisons=1, n_max: int = N_MAX, target: float = POWER) -> np.ndarray:
    """Whether a comparison cannot reach ``target`` (80%) power of resolving within ``n_max``
    repeats, for the difference ``effect`` (the observed one, or a stated one such as the paper's)
    at spread ``sd``: ``final_power`` below target.  Undefined inputs (NaN) are not futile: there
    is no evidence yet.  Dropping a futile comparison never resolves anything, so it keeps the
    error rate; it does cost the power the comparison had left, as any futility stop does."""
    pw = final_power(effect, sd, paired, open_comparisons, n_max)
    return np.where(np.isnan(pw), False, pw < target)


def next_look_chance(n, diff, sd, paired, open_comparisons=1, n_min: int = N_MIN, n_max: int = N_MAX) -> np.ndarray:
    """The chance that an open comparison with ``n`` repeats so far (observed difference ``diff``,
    spread ``sd``) resolves at its next look, after one more repeat; 0 at ``n_max``.

    The estimate is conditional power with the observed difference taken as true (Lan & Wittes'
    B-value argument): the statistic after n repeats is t_n = diff / (sd sqrt(scale / n)); one more
    repeat adds an independent step of drift t_n / sqrt(n) and unit variance to the sum
    sqrt(n) t_n, so t_{n+1} is about normal with mean t_n sqrt((n+1) / n) and variance 1 / (n+1)
    (the spread taken as known).  It resolves when |t_{n+1}| reaches the t quantile of the next
    look's nominal level, at Holm's level ALPHA / open_comparisons, the level the next comparison
    of the family to resolve needs (for the others this under-states the chance)."""
    n, diff, sd = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (n, diff, sd)))
    nxt = n + 1
    crit = sps.t.isf(_levels(nxt, open_comparisons, paired, n_min, n_max) / 2, _df(nxt, paired))
    with np.errstate(divide="ignore", invalid="ignore"):
        t_now = diff / (sd * np.sqrt(_scale(paired) / n))
        mean = t_now * np.sqrt(nxt / n)
        chance = sps.norm.cdf((mean - crit) * np.sqrt(nxt)) + sps.norm.cdf((-mean - crit) * np.sqrt(nxt))
    chance = np.where(sd == 0, np.where(diff == 0, 0.0, 1.0), chance)
    return np.where((n >= n_max) | np.isnan(chance), 0.0, chance)


def repeat_value(n, diff, sd, paired, cost_s, is_resolved=False, open_comparisons=1, n_max: int = N_MAX) -> np.ndarray:
    """What one more repeat of a comparison is worth, per second: the rise in its chance of being
    resolved at the next look (from 0, since it is open, to ``next_look_chance``) over ``cost_s``,
    the seconds that repeat costs (the cost model's estimate for the cells it runs).  0 once the
    comparison is resolved or at ``n_max``.  The scheduler runs the repeat worth the most."""
    cost_s = np.asarray(cost_s, dtype=float)
    if np.any(cost_s <= 0):
        raise ValueError("a repeat's cost must be positive seconds")
    chance = next_look_chance(n, diff, sd, paired, open_comparisons, n_max=n_max)
    return np.where(is_resolved, 0.0, chance) / cost_s


def lookahead_value(
    n, diff, sd, paired, cost_s, is_resolved=False, open_comparisons=1, n_max: int = N_MAX, n_min: int = N_MIN
) -> np.ndarray:
    """What racing a comparison on is worth, per second: over the looks k = n+1..n_max still to
    come, the best chance of resolving at look k per second of the k - n repeats it takes to
    get there (``cost_s`` is one repeat's seconds).  The default of the racing scheduler.

    ``repeat_value`` sees only the next look, and early O'Brien-Fleming boundaries are so far
    off that its chances there are 1e-47 and less for a comparison that 10 repeats resolve with
    power 0.99: the scheduler then ranks comparisons by those vanishing numbers, not by cost or
    by what the remaining looks can do.  Here the chance at look k is the same conditional power
    (``next_look_chance``'s argument, k - n repeats ahead): t_k is about normal with mean
    t_n sqrt(k / n) and variance (k - n) / k, and resolves when |t_k| reaches look k's nominal
    level at Holm's level ALPHA / open_comparisons.  (It is the chance at look k alone; an
    earlier crossing only adds to it.)  0 once resolved, at ``n_max``, or before ``n_min``."""
    cost_s = np.asarray(cost_s, dtype=float)
    if np.any(cost_s <= 0):
        raise ValueError("a repeat's cost must be positive seconds")
    n, diff, sd = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (n, diff, sd)))
    best = np.zeros(n.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_now = diff / (sd * np.sqrt(_scale(paired) / n))
        for k in range(n_min + 1, n_max + 1):
            ahead = k - n
            crit = sps.t.isf(_levels(np.full(n.shape, k), open_comparisons, paired, n_min, n_max) / 2, _df(k, paired))
            mean, spread = t_now * np.sqrt(k / n), np.sqrt(ahead / k)
            chance = sps.norm.cdf((mean - crit) / spread) + sps.norm.cdf((-mean - crit) / spread)
            chance = np.where(sd == 0, np.where(diff == 0, 0.0, 1.0), chance)
            rate = np.where((ahead > 0) & ~np.isnan(chance), chance / np.maximum(ahead, 1), 0.0)
            best = np.maximum(best, rate)
    best = np.where((n < n_min) | (n >= n_max), 0.0, best)
    return np.where(is_resolved, 0.0, best) / cost_s
