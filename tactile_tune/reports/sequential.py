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
at the interim levels Holm's (monotone) step-down resolves nothing that the full design, every
comparison run to ``N_MAX``, would not: the family-wise error of any stopping is at most the
full design's.  (The close-out, below, gives that bound up.)
In code, ``crossed`` has, for each comparison and each level ``ALPHA / j`` (j = 1..m), whether
that level's test has crossed, and ``holm_sequential`` turns it into the resolved set, without
computing the p-values themselves.

**The last look: the close-out.**  O'Brien-Fleming spending keeps its error for the looks near
``N_MAX``, and a budget of minutes ends most comparisons at 3 to 5 repeats, where the interim
levels (3e-4 at 3) resolve next to nothing: a difference of 27 points over 3 repeats, its
interval 10 points wide, stayed "not resolved".  So once a race has ended (budget spent, or
every comparison settled), each comparison's last look spends all its level left
(``closeout_levels``: the fixed test's 0.05 at 3 repeats, where no earlier look has spent any;
less what the earlier looks spent, after more), as a fixed design of that many repeats would.
Lan & DeMets' spending approach allows an analysis to be made the last when that choice is not
driven by the comparison's own data.  Racing's choices are: a comparison near its boundary is
worth more and gets the repeats, so its last look comes when the budget ends; one far from it
gets none, or is dropped as futile (also against a paper difference its data contradict, which
can then resolve it as contradicted).  That is mostly the opposite of stopping where the test
would pass, which is what inflates error, but it is no proof, so
``tests/reports/test_sequential.py`` simulates the racing itself (shared budgets, futility by
the observed difference or a stated one of either sign, families of 1 to 7, paired and Welch)
and checks the family-wise rate, and checks that a scheduler that does stop where the
close-out would pass breaks it.  Not simulated: two families sharing a cell (cluster at N = 2
reads the trials of "N=2 vs N=1"), whose last looks then move together.  A race that was
interrupted is judged at the interim levels (its comparisons may still get repeats), and a race
that has ended is not raced again (``orchestrator/sweep.py``): a second last look would spend
the level twice.

**Futility** (``futile``) and **the value of one more repeat** (``lookahead_value``) are for the
scheduler.  A comparison is futile when its chance of resolving within ``N_MAX``, given its
repeats so far, is under 10% (``conditional_power``).

Everything takes arrays of studies, like ``stats.resolved``, so the simulations stay vectorised.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy import stats as sps

from tactile_tune.reports.stats import ALPHA, t_tests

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


@functools.cache
def closeout_levels(level: float, paired: bool, n_min: int = N_MIN, n_max: int = N_MAX) -> np.ndarray:
    """The nominal p-value look n = n_min..n_max must reach when it is the comparison's last: the
    level that spends all of ``level`` the looks before it (at ``nominal_levels``) left unspent.

    Read off the same simulated null comparisons as ``nominal_levels``: among those that have not
    crossed at the looks before n, the largest p-value that lets the rest of the error cross at n.
    At the first look it is the fixed test's ``level`` (no look before it has spent any); at
    ``n_max`` the last look's ``nominal_levels``.  A comparison whose repeats end before
    ``n_max`` (the budget ran out, or racing dropped it) is tested at its last look with this
    level: the Lan-DeMets argument that any look may be made the last holds when that choice
    does not depend on the comparison's own data; racing's choices do, so
    ``tests/reports/test_sequential.py`` simulates the racing itself and checks the family-wise
    rate."""
    p = null_pvalues(paired, n_min, n_max)
    interim = nominal_levels(level, paired, n_min, n_max)
    total = int(np.floor(level * len(p)))
    out = np.zeros(len(interim))
    inside = np.ones(len(p), dtype=bool)
    for k in range(len(interim)):
        q = total - int((~inside).sum())  # paths the error has left to cross
        out[k] = np.partition(p[inside, k], q - 1)[q - 1] if q > 0 else 0.0
        inside &= ~(p[:, k] <= interim[k])
    # Never more lenient than the fixed test at the same level: Welch's test at 3 repeats with
    # equal spreads is conservative enough that the simulation would allow p up to 0.067, a level
    # its approximation does not hold to where the spreads differ.
    out = np.minimum(out, level)
    out.flags.writeable = False
    return out


def level_table(m: int, paired: bool, n_min: int = N_MIN, n_max: int = N_MAX, last: bool = False) -> np.ndarray:
    """(m, looks): row j - 1 is ``nominal_levels(ALPHA / j)``, the levels Holm's procedure can give a
    comparison of a family of m; with ``last``, ``closeout_levels(ALPHA / j)``."""
    levels = closeout_levels if last else nominal_levels
    return np.stack([levels(ALPHA / j, paired, n_min, n_max) for j in range(1, m + 1)])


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


def crossed(p, paired: bool, n_min: int = N_MIN, n_max: int = N_MAX, last=None) -> np.ndarray:
    """(..., m, m) bool from (..., m, looks) look p-values of a family of m comparisons (looks
    n = n_min, n_min + 1, ...; NaN where a look was not taken): entry [..., i, j - 1] says whether
    comparison i's sequential test at level ALPHA / j has crossed at some look so far.  ``last``
    (..., m), optional: the index of each comparison's last look, tested at ``closeout_levels``
    (-1: none is last, the comparison may still get repeats)."""
    p = np.asarray(p, dtype=float)
    m, looks = p.shape[-2], p.shape[-1]
    if looks > n_max - n_min + 1:
        raise ValueError(f"{looks} looks from {n_min} repeats go past the planned maximum of {n_max}")
    table = level_table(m, paired, n_min, n_max)[:, :looks]  # (m levels, looks)
    out = (p[..., :, None, :] <= table).any(-1)  # NaN compares False: a look not taken never crosses
    if last is None:
        return out
    last = np.broadcast_to(np.asarray(last, dtype=int), p.shape[:-1])
    if np.any(last >= looks):
        raise ValueError(f"a last look at index {int(last.max())} of {looks} looks taken")
    at = np.clip(last, 0, max(looks - 1, 0))
    p_last = np.take_along_axis(p, at[..., None], -1) if looks else np.full(p.shape[:-1] + (1,), np.nan)
    final = level_table(m, paired, n_min, n_max, last=True).T[at]  # (..., m, m levels)
    return out | ((p_last <= final) & (last >= 0)[..., None])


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


def resolved(a, b, paired: bool, n=None, n_min: int = N_MIN, n_max: int = N_MAX, final=False) -> np.ndarray:
    """The rule, vectorised: ``a`` and ``b`` are (..., m, R) arrays, a family of m comparisons of up
    to R <= n_max repeats each, in repeat order; ``n`` (..., m), optional, the repeats
    each comparison has had (the rest of its row is ignored).  Which of the m are resolved, having
    looked after every repeat from n_min to each one's n.  ``final`` (bool, or (..., m)): the
    comparisons whose repeats have ended, their look at n tested at ``closeout_levels``; the others
    are judged as the race goes (an interim analysis: they may still get repeats)."""
    p = look_pvalues(a, b, paired, n_min)
    n = np.full(p.shape[:-1], n_min + p.shape[-1] - 1) if n is None else np.asarray(n)
    taken = n_min + np.arange(p.shape[-1]) <= n[..., None]
    p = np.where(taken, p, np.nan)
    last = np.where(np.asarray(final) & (n >= n_min), n - n_min, -1)
    return holm_sequential(crossed(p, paired, n_min, n_max, last=last))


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


FUTILITY = 0.10  # racing drops a comparison whose chance of resolving within n_max is under this


def conditional_power(
    n, diff, sd, paired, *, effect=None, open_comparisons=1, n_min: int = N_MIN, n_max: int = N_MAX
) -> np.ndarray:
    """The chance that a comparison with ``n`` repeats so far (observed difference ``diff``, spread
    ``sd``) resolves at its last look if it is raced on to ``n_max`` repeats and the true
    difference is ``effect`` (the observed one where None or NaN): conditional power, the B-value
    argument of Lan & Wittes.  On the scale of the statistic with the spread taken as known, the
    sum of the n differences so far is n * diff; the n_max - n to come add (n_max - n) * effect
    and variance (n_max - n) sd^2 * scale, so t at n_max is about normal with mean
    (n diff + (n_max - n) effect) / (sd sqrt(scale n_max)) and variance (n_max - n) / n_max.  It
    resolves when |t| reaches the t quantile of the last look's level at Holm's level
    ALPHA / open_comparisons.  Earlier looks only add to it.  NaN where the spread is undefined."""
    n, diff, sd = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (n, diff, sd)))
    effect = diff if effect is None else np.where(np.isnan(np.asarray(effect, dtype=float)), diff, effect)
    crit = sps.t.isf(_levels(np.full(n.shape, n_max), open_comparisons, paired, n_min, n_max) / 2, _df(n_max, paired))
    with np.errstate(divide="ignore", invalid="ignore"):
        unit = sd * np.sqrt(_scale(paired) * n_max)
        mean = (n * diff + (n_max - n) * effect) / unit
        spread = np.sqrt(np.maximum(n_max - n, 0) / n_max)
        out = sps.norm.cdf((mean - crit) / spread) + sps.norm.cdf((-mean - crit) / spread)
        at_end = np.abs(mean) >= crit  # no repeats to come: the look itself decides
        out = np.where(spread == 0, at_end.astype(float), out)
    return np.where(sd == 0, np.where(diff == 0, 0.0, 1.0), out)


def futile(
    n, diff, sd, paired, *, effect=None, open_comparisons=1, n_min: int = N_MIN, n_max: int = N_MAX
) -> np.ndarray:
    """Whether racing a comparison on is futile: its ``conditional_power`` of resolving within
    ``n_max`` repeats, at ``effect`` (a stated difference, such as the paper's) or else the observed
    one, is under ``FUTILITY`` (10%).  Undefined inputs (NaN) are not futile: there is no evidence
    yet.  A comparison dropped as futile has its last look tested at ``closeout_levels`` once the
    race ends, so the drop can resolve it (a difference against the paper's sign, say): a choice
    that depends on its data, simulated with the racing, paper differences included, in
    ``tests/reports/test_sequential.py``."""
    cp = conditional_power(
        n, diff, sd, paired, effect=effect, open_comparisons=open_comparisons, n_min=n_min, n_max=n_max
    )
    # at n_max no repeat is to come: the comparison has its most repeats, it is not futile
    return np.where(np.isnan(cp) | (np.asarray(n) >= n_max), False, cp < FUTILITY)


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
