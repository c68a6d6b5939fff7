"""The rule for adding repeats while a budget lasts, calibrated by simulation.

The study model is test_calibration.py's: k values, repeat r shares a seed effect across the values
(sd tau, tau^2 = SHARED) in paired studies and nothing in unpaired ones, one "seed sd" of spread
per cell; value 0 against each other value, a family of k - 1.  The adaptive design looks after
every repeat from 3 to 10 and stops adding repeats to a comparison once it is resolved.
"""

import functools

import numpy as np
import pytest
from scipy import stats as sps

from tactile_tune.reports import sequential as seq
from tactile_tune.reports.stats import ALPHA, holm, power, resolved, t_tests
from tests.reports.test_calibration import EFFECT, SHARED, _split, _study

SIMS = 2000
FAMILIES = range(2, 9)  # values per study: families of 1 to 7 comparisons
LOOKS = np.arange(seq.N_MIN, seq.N_MAX + 1)

# The bound on a simulated family-wise rate: 0.05 plus 2 binomial standard errors of a rate of
# 0.05 over SIMS studies (0.0097).  A rule whose true rate is 5% exceeds it in about 2% of designs;
# none of the 14 designs below is at 5% (the rule spends at most 5%, and less where the looks are
# few or a family's comparisons share value 0's cell), and the pooled rate must be at most 5%.
BOUND = ALPHA + 2 * np.sqrt(ALPHA * (1 - ALPHA) / SIMS)


def race(a, b, paired: bool, decide):
    """The adaptive design on (sims, m, N_MAX) repeats: look after each repeat from N_MIN, stop each
    comparison once resolved.  ``decide(a, b, paired, n)`` says which are resolved given each
    comparison's repeats so far.  Returns (resolved, repeats per comparison)."""
    n = np.full(a.shape[:-1], seq.N_MIN)
    done = decide(a[..., : seq.N_MIN], b[..., : seq.N_MIN], paired, n)
    for look in LOOKS[1:]:
        n = np.where(done, n, look)  # a resolved comparison gets no more repeats
        done = done | decide(a[..., :look], b[..., :look], paired, n)
    return done, n


def sequential_rule(a, b, paired, n):
    return seq.resolved(a, b, paired, n)


def naive_rule(a, b, paired, n):
    """The fixed rule (``stats.resolved``: Holm over 5% t-tests) at every look, each comparison
    tested on its own repeats so far."""
    p = seq.look_pvalues(a, b, paired)  # (..., m, looks so far)
    return holm(np.take_along_axis(p, (n - seq.N_MIN)[..., None], -1)[..., 0])


@functools.cache
def null_rates(seed=0) -> tuple[dict, dict]:
    """Family-wise false-resolution rate per (paired, k) with no true difference: the sequential
    rule and the naive one, on the same simulated studies."""
    rng = np.random.default_rng(seed)
    ours, naive = {}, {}
    for paired in (True, False):
        for k in FAMILIES:
            a, b = _split(_study(rng, SIMS, k, seq.N_MAX, paired))
            ours[(paired, k)] = race(a, b, paired, sequential_rule)[0].any(-1).mean()
            naive[(paired, k)] = race(a, b, paired, naive_rule)[0].any(-1).mean()
    return ours, naive


def test_no_true_difference_resolves_at_most_5_percent_of_adaptive_studies():
    ours = null_rates()[0]
    print({key: round(float(v), 4) for key, v in ours.items()})
    assert max(ours.values()) <= BOUND, max(ours.items(), key=lambda kv: kv[1])
    assert np.mean(list(ours.values())) <= ALPHA


def test_the_fixed_rule_at_every_look_breaks_the_rate():
    naive = null_rates()[1]
    print({key: round(float(v), 4) for key, v in naive.items()})
    assert min(naive.values()) > BOUND, min(naive.items(), key=lambda kv: kv[1])


@functools.cache
def power_runs(seed=1) -> dict:
    """Per (paired, k), value 0 EFFECT seed sds better than every other, on the same simulated
    studies: the share that resolve value 0 against value 1 adaptively; the trials that takes
    (value 0's cell runs as long as its longest comparison) over the fixed design's k * N_MAX; the
    fixed design's share at N_MAX repeats, and at the adaptive design's mean trials per cell,
    rounded up; and the power of the last look alone (``stats.power`` at its nominal level for
    Holm's ALPHA / (k - 1)), a lower bound on the rule's."""
    rng = np.random.default_rng(seed)
    out = {}
    for paired in (True, False):
        sd = np.sqrt(2 * (1 - SHARED)) if paired else 1.0  # of the paired differences / of one cell
        for k in FAMILIES:
            a, b = _split(_study(rng, SIMS, k, seq.N_MAX, paired, best=EFFECT))
            done, n = race(a, b, paired, sequential_rule)
            trials = (n.max(-1) + n.sum(-1)).mean()
            same = int(np.ceil(trials / k))
            out[(paired, k)] = {
                "adaptive": done[:, 0].mean(),
                "ratio": trials / (k * seq.N_MAX),
                "fixed": resolved(a, b, paired)[:, 0].mean(),
                "same_cost": resolved(a[..., :same], b[..., :same], paired)[:, 0].mean(),
                "bound": power(seq.N_MAX, EFFECT, sd, paired, alpha=seq.nominal_levels(ALPHA / (k - 1), paired)[-1]),
            }
    return out


def test_the_adaptive_rule_needs_fewer_trials_for_the_power():
    got = power_runs()
    for key, r in got.items():
        print(key, {name: round(float(v), 3) for name, v in r.items()})
    ratio = np.mean([r["ratio"] for r in got.values()])
    print(f"mean trials, adaptive / fixed design of {seq.N_MAX} repeats: {ratio:.2f}")
    se = np.sqrt(0.25 / SIMS)  # the largest binomial standard error of a simulated power
    for key, r in got.items():
        assert r["ratio"] < 1, key
        # the fixed design spending as many trials (rounded up) reaches no more power
        assert r["adaptive"] >= r["same_cost"], (key, r)
        # the last look alone is a lower bound
        assert r["adaptive"] >= r["bound"] - 2 * se, (key, r)
        # The fixed design's power at N_MAX itself is not reached: no rule that may stop earlier can
        # beat the t-test on all N_MAX repeats (the most powerful scale-invariant test on them).
        # O'Brien-Fleming spending keeps the loss small; measured at most 4 points.
        assert r["adaptive"] >= r["fixed"] - 0.05, (key, r)


# -- a budgeted race, closed out at each comparison's last look -------------------------------------------

BUDGETS = (0, 5, 40)  # trials after the first pass: none, a few, enough for most comparisons


def budget_race(a, b, paired: bool, extra: int, schedule: str = "racing", effect=None):
    """The racing scheduler's rule (``orchestrator/racing.py``) on (sims, m, N_MAX) repeats of a
    family of m comparisons of value 0 against each other value: every comparison gets N_MIN
    repeats, then ``extra`` more trials go one repeat at a time to the open comparison (not
    resolved at the interim levels, not futile, under N_MAX) with the highest ``lookahead_value``
    that fits; a repeat costs a trial of the comparison's other cell, and one of value 0's when no
    comparison has had that repeat yet.  Then every comparison's last look is closed out.
    ``schedule="freeze"`` is the scheduler the close-out must not have: it stops racing a
    comparison as soon as the close-out would resolve it, and races the others.  ``effect``: the
    paper's difference futility judges by, as racing does where the paper gives one (None: the
    observed difference).  Returns (resolved, repeats per comparison)."""
    sims, m, _ = a.shape
    p = seq.look_pvalues(a, b, paired)
    at_look = [t_tests(a[..., :k], b[..., :k], paired, interval=False) for k in LOOKS]
    diffs, sds = np.stack([t[0] for t in at_look], -1), np.stack([t[4] for t in at_look], -1)
    n, left, rows = np.full((sims, m), seq.N_MIN), np.full(sims, extra), np.arange(sims)
    for _ in range(extra):
        look = (n - seq.N_MIN)[..., None]
        done = seq.holm_sequential(seq.crossed(np.where(LOOKS <= n[..., None], p, np.nan), paired))
        d, s = np.take_along_axis(diffs, look, -1)[..., 0], np.take_along_axis(sds, look, -1)[..., 0]
        open_in = np.maximum(1, m - done.sum(-1, keepdims=True))
        cost = 1 + (n + 1 > n.max(-1, keepdims=True))
        futile = seq.futile(n, d, s, paired, effect=effect, open_comparisons=open_in)
        ok = ~done & ~futile & (n < seq.N_MAX) & (cost <= left[:, None])
        if schedule == "racing":
            v = seq.lookahead_value(n, d, s, paired, cost.astype(float), open_comparisons=open_in)
        else:
            would = np.take_along_axis(p, look, -1)[..., 0] <= seq.closeout_levels(ALPHA / m, paired)[look[..., 0]]
            ok &= ~would
            v = 1.0 / cost
        v = np.where(ok, v, -1.0)
        pick, go = v.argmax(-1), v.max(-1) >= 0
        if not go.any():
            break
        n[rows[go], pick[go]] += 1
        left -= np.where(go, cost[rows, pick], 0)
    return seq.resolved(a, b, paired, n=n, final=True), n


# The paper's difference, in spreads of the paired differences (or of one cell, unpaired), that
# futility may judge by: none (the observed one), one each way.  Against a true difference of 0,
# a stated +1 keeps comparisons whose data lean its way and drops, as futile, the ones that lean
# the other way, hard, whose last look is then closed out: the case where a drop can resolve.
EFFECTS = (None, 1.0, -1.0)


@functools.cache
def budget_null_rates(seed=10) -> tuple[dict, dict]:
    """Family-wise false-resolution rate per (paired, k, extra, effect) with no true difference,
    racing and closed out; and the freezing scheduler's at the middle budget, on the same studies."""
    rng = np.random.default_rng(seed)
    ours, frozen = {}, {}
    for paired in (True, False):
        sd = np.sqrt(2 * (1 - SHARED)) if paired else 1.0
        for k in FAMILIES:
            a, b = _split(_study(rng, SIMS, k, seq.N_MAX, paired))
            for extra in BUDGETS:
                for e in EFFECTS if extra else (None,):  # no trial past the first pass: futility is moot
                    got = budget_race(a, b, paired, extra, effect=None if e is None else e * sd)[0]
                    ours[(paired, k, extra, e)] = got.any(-1).mean()
            frozen[(paired, k)] = budget_race(a, b, paired, BUDGETS[1], "freeze")[0].any(-1).mean()
    return ours, frozen


def test_a_budgeted_race_closed_out_resolves_at_most_5_percent_of_null_studies():
    ours = budget_null_rates()[0]
    print({key: round(float(v), 4) for key, v in ours.items()})
    assert max(ours.values()) <= BOUND, max(ours.items(), key=lambda kv: kv[1])
    # pooled per budget, so that the first pass's conservative designs do not hide the others
    for extra in BUDGETS:
        pooled = np.mean([v for key, v in ours.items() if key[2] == extra])
        assert pooled <= ALPHA, (extra, pooled)


def test_stopping_where_the_closeout_would_pass_breaks_the_rate():
    # the check has teeth: the close-out is valid for racing's choices, not for any
    frozen = budget_null_rates()[1]
    print({key: round(float(v), 4) for key, v in frozen.items()})
    assert np.mean(list(frozen.values())) > 1.5 * ALPHA
    # every paired design (measured: 8 to 10%); Welch's large families are conservative enough
    # at 3 to 5 repeats to hide it
    assert all(v > BOUND for (paired, _), v in frozen.items() if paired)


def test_a_budgeted_race_resolves_what_the_fixed_design_of_its_first_pass_does_and_more():
    """Value 0 EFFECT seed sds better than every other: the share of studies that resolve value 0
    against value 1.  With no trials past the first pass, the close-out is the fixed 3-repeat
    design (its levels are capped at it); every trial racing adds can only help."""
    rng = np.random.default_rng(11)
    se = np.sqrt(0.25 / SIMS)
    for paired in (True, False):
        for k in (2, 4, 8):
            a, b = _split(_study(rng, SIMS, k, seq.N_MAX, paired, best=EFFECT))
            fixed = resolved(a[..., : seq.N_MIN], b[..., : seq.N_MIN], paired)[:, 0].mean()
            got = [budget_race(a, b, paired, extra)[0][:, 0].mean() for extra in BUDGETS]
            print(paired, k, round(float(fixed), 3), [round(float(g), 3) for g in got])
            assert got[0] >= fixed - 2 * se, (paired, k)
            assert got[0] <= got[1] <= got[2] and got[2] > fixed + 0.2, (paired, k)


# -- the boundaries -----------------------------------------------------------------------------------


def test_the_boundaries_spend_the_planned_error_at_each_look():
    # on null comparisons other than the ones the levels were read from, paired and Welch
    rng = np.random.default_rng(3)
    planned = np.diff(seq.spent(LOOKS / seq.N_MAX), prepend=0)
    for paired in (True, False):
        a = rng.standard_normal((100_000, seq.N_MAX))
        b = np.zeros_like(a) if paired else rng.standard_normal(a.shape)
        cross = seq.look_pvalues(a, b, paired) <= seq.nominal_levels(ALPHA, paired)
        first = np.where(cross.any(1), cross.argmax(1), -1)
        got = np.array([(first == k).mean() for k in range(len(LOOKS))])
        assert np.abs(got - planned).max() < 4 * np.sqrt(planned.max() / 100_000), (paired, got, planned)
    assert seq.spent(1.0) == pytest.approx(ALPHA)
    assert seq.spent(0.3) < ALPHA / 100  # three repeats out of ten spend almost nothing


def test_the_closeout_spends_the_rest_of_the_level_at_any_last_look():
    rng = np.random.default_rng(12)
    for paired in (True, False):
        a = rng.standard_normal((100_000, seq.N_MAX))
        b = np.zeros_like(a) if paired else rng.standard_normal(a.shape)
        p = seq.look_pvalues(a, b, paired)
        interim, last = seq.nominal_levels(ALPHA, paired), seq.closeout_levels(ALPHA, paired)
        for k in range(len(LOOKS)):
            rate = ((p[:, :k] <= interim[:k]).any(1) | (p[:, k] <= last[k])).mean()
            tol = 3 * np.sqrt(ALPHA / 100_000)
            assert rate <= ALPHA + tol, (paired, k, rate)
            # all of 5%, where the level is not capped at the fixed test's (Welch's at 3 to 6
            # repeats is, and spends 3.5% to 4.8% there, measured)
            if last[k] < ALPHA:
                assert rate >= ALPHA - tol, (paired, k, rate)
        assert np.all(last >= interim)  # the last look may spend what the interim ones kept
        assert last[-1] == pytest.approx(interim[-1], abs=5e-4)  # the planned last look: the same up to Monte Carlo
        table = seq.level_table(8, paired, last=True)  # Holm's hand-on needs it to widen with the level
        assert np.all(np.diff(table, axis=0) <= 0)


def test_the_boundaries_widen_with_the_level_at_every_look():
    # what lets Holm hand a resolved comparison's level on to the others (the module docstring)
    for paired in (True, False):
        table = seq.level_table(8, paired)
        assert np.all(np.diff(table, axis=0) <= 0)  # ALPHA / j: no more lenient as j grows, at any look
        assert np.all(np.diff(table[:, -1]) < 0)
        assert np.all(np.diff(table, axis=1) > 0)  # and the later the look, the more it may spend
        assert 0.5 * ALPHA < table[0, -1] < ALPHA  # the last look keeps most of the level


def test_holm_on_the_sequential_tests_by_hand():
    # one look, so each comparison's sequential p-value is its p over the look's nominal level
    lv = seq.level_table(3, True)[:, 0]  # the first look's levels at ALPHA, ALPHA/2, ALPHA/3
    p = np.array([lv[2] * 0.9, lv[1] * 0.9, lv[0] * 0.9])[:, None]  # step 1, 2 and 3 each just pass
    assert seq.holm_sequential(seq.crossed(p, True)).tolist() == [True, True, True]
    p2 = np.array([lv[2] * 1.1, lv[1] * 0.9, lv[0] * 0.9])[:, None]  # none passes the first step
    assert not seq.holm_sequential(seq.crossed(p2, True)).any()
    p3 = np.array([lv[2] * 0.9, lv[1] * 1.1, lv[0] * 0.9])[:, None]  # only the first step passes
    assert seq.holm_sequential(seq.crossed(p3, True)).tolist() == [True, False, False]
    assert not seq.holm_sequential(seq.crossed(np.full((3, 1), np.nan), True)).any()  # no look taken


@pytest.mark.filterwarnings("ignore:Precision loss")  # scipy, on the constant differences below
def test_a_resolved_comparison_stays_resolved_and_looks_past_the_maximum_are_refused():
    rng = np.random.default_rng(4)
    a, b = _split(_study(rng, 500, 4, seq.N_MAX, True, best=EFFECT))
    before = seq.resolved(a[..., :6], b[..., :6], True)
    after = seq.resolved(a, b, True)
    assert before.any() and np.all(after[before])
    with pytest.raises(ValueError):
        seq.crossed(np.zeros((3, seq.N_MAX - seq.N_MIN + 2)), True)
    with pytest.raises(ValueError, match="last look at index 2 of 2"):  # a last look not taken
        seq.crossed(np.zeros((3, 2)), True, last=np.array([0, 1, 2]))
    assert not seq.resolved(a[..., :2], b[..., :2], True).any()  # no look before N_MIN repeats
    # a constant nonzero difference has no spread: resolved, as stats.compare_paired says
    ones = np.ones((1, 1, 4))
    assert seq.resolved(ones, ones * 0.5, True).all() and not seq.resolved(ones, ones, True).any()


# -- futility and the value of one more repeat ----------------------------------------------------------


def test_futility_is_conditional_power_under_10_percent():
    sd = 1.0
    # three repeats at 2 sds, paired: raced on, 10 repeats resolve it almost surely
    assert seq.conditional_power(3, 2.0, sd, True) > 0.95 and not seq.futile(3, 2.0, sd, True)
    assert seq.futile(3, 0.05, sd, True) and seq.futile(3, 0.0, sd, False)  # next to no difference
    # a stated difference (the paper's) in place of the observed one
    assert not seq.futile(3, 0.05, sd, True, effect=2.0)
    assert not seq.futile(3, 2.0, sd, True, effect=0.0)  # the data so far still count
    assert seq.futile(8, 0.3, sd, True, effect=0.0)  # but not for long
    # the same difference: futile unpaired, not paired; in a large family sooner
    assert seq.futile(3, 0.5, sd, False) and not seq.futile(3, 0.5, sd, True)
    cps = [float(seq.conditional_power(5, 0.6, sd, True, open_comparisons=j)) for j in (1, 3, 7)]
    assert cps[0] > cps[1] > cps[2]
    assert not seq.futile(3, np.nan, sd, True)  # no evidence yet
    effects = np.linspace(0, 3, 31)
    cp = seq.conditional_power(4, effects, sd, True)
    assert np.all(np.diff(cp) >= 0) and np.all(np.diff(cp[:10]) > 0) and cp[0] < 0.01 and cp[-1] > 0.999
    assert seq.futile(4, effects, sd, True).tolist() == (cp < seq.FUTILITY).tolist()
    # at the last look nothing is to come: the look decides
    assert float(seq.conditional_power(seq.N_MAX, 1.0, sd, True)) == 1.0
    assert float(seq.conditional_power(seq.N_MAX, 0.1, sd, True)) == 0.0
    assert not seq.futile(seq.N_MAX, 0.1, sd, True)  # it has its most repeats, which racing says


def test_conditional_power_is_right_on_average_and_optimistic_with_few_repeats():
    """Paired comparisons at a true 0.7 sds, 4 repeats in: the estimate at the true difference
    against the share that the 6 repeats to come take past the last look's level.  With the
    spread known it is within 5 points (the normal model, 0.35 for 0.40 measured).  With the
    spread estimated from 4 repeats it is optimistic (1 / s over-estimates 1 / sd by 38% on
    average at 3 degrees of freedom: 0.49 measured), so futility errs towards racing on."""
    rng = np.random.default_rng(7)
    n, true_diff = 4, 0.7
    d = true_diff + rng.standard_normal((20_000, seq.N_MAX))
    p_end = sps.ttest_1samp(d, 0, axis=1).pvalue
    hit = p_end <= seq.nominal_levels(ALPHA, True)[-1]
    known = seq.conditional_power(n, d[:, :n].mean(1), 1.0, True, effect=true_diff)
    assert abs(known.mean() - hit.mean()) < 0.05, (known.mean(), hit.mean())
    est = seq.conditional_power(n, d[:, :n].mean(1), d[:, :n].std(1, ddof=1), True, effect=true_diff)
    assert est.mean() > hit.mean()
    hi = known > np.median(known)  # and it ranks
    assert hit[hi].mean() > hit[~hi].mean() + 0.1


def test_the_value_of_one_more_repeat():
    diffs = np.linspace(0, 3, 31)
    v = seq.repeat_value(5, diffs, 1.0, True, cost_s=60.0)
    assert np.all(np.diff(v) >= 0) and v[0] < 1e-3 / 60 and v[-1] > 0.5 / 60  # monotone in the difference
    assert np.all(v <= 1 / 60)  # a chance over the cost
    assert seq.repeat_value(5, 2.0, 1.0, True, 30.0) == pytest.approx(2 * seq.repeat_value(5, 2.0, 1.0, True, 60.0))
    assert seq.repeat_value(5, 2.0, 1.0, True, 60.0, is_resolved=True) == 0
    assert seq.repeat_value(seq.N_MAX, 2.0, 1.0, True, 60.0) == 0  # no look after the maximum
    # pairing and a smaller family make the same difference worth more
    assert seq.repeat_value(7, 1.0, 1.0, True, 60.0) > seq.repeat_value(7, 1.0, 1.0, False, 60.0)
    assert seq.repeat_value(7, 1.0, 1.0, True, 60.0) > seq.repeat_value(7, 1.0, 1.0, True, 60.0, open_comparisons=5)
    with pytest.raises(ValueError):
        seq.repeat_value(5, 1.0, 1.0, True, 0.0)


def test_the_look_ahead_value_sees_past_the_next_look():
    """Three repeats of a paired comparison at 2 seed sds: 10 repeats resolve it with power 0.99,
    the next look almost never (its chance is about 1e-40), and the look-ahead value says so."""
    assert seq.repeat_value(3, 2.0, 1.0, True, 1.0) < 1e-30
    v = float(seq.lookahead_value(3, 2.0, 1.0, True, 1.0))
    assert 0.1 < v < 0.5  # a chance of about 1 spread over the 4 to 7 repeats it needs
    # one look left: the look-ahead is the next look's chance
    assert seq.lookahead_value(9, 1.0, 1.0, True, 1.0) == pytest.approx(float(seq.next_look_chance(9, 1.0, 1.0, True)))
    diffs = np.linspace(0, 3, 31)
    v = seq.lookahead_value(4, diffs, 1.0, True, cost_s=60.0)
    assert np.all(np.diff(v) >= -1e-12) and np.all(v <= 1 / 60)  # monotone; a chance per repeat over the cost
    assert seq.lookahead_value(4, 2.0, 1.0, True, 30.0) == pytest.approx(
        2 * seq.lookahead_value(4, 2.0, 1.0, True, 60.0)
    )
    assert seq.lookahead_value(4, 2.0, 1.0, True, 60.0, is_resolved=True) == 0
    assert seq.lookahead_value(seq.N_MAX, 2.0, 1.0, True, 60.0) == 0
    assert seq.lookahead_value(5, 1.0, 1.0, True, 60.0) > seq.lookahead_value(
        5, 1.0, 1.0, True, 60.0, open_comparisons=5
    )
    with pytest.raises(ValueError):
        seq.lookahead_value(5, 1.0, 1.0, True, 0.0)


def test_the_next_look_chance_is_right_on_average():
    # a comparison just short of its boundary: the estimate against a simulation of the next repeat
    rng = np.random.default_rng(6)
    n, true_diff, sd = 6, 1.0, 1.0
    d = true_diff + sd * rng.standard_normal((20_000, n + 1))
    p_now = sps.ttest_1samp(d[:, :n], 0, axis=1).pvalue
    p_next = sps.ttest_1samp(d, 0, axis=1).pvalue
    lv = seq.nominal_levels(ALPHA, True)
    open_now = p_now > lv[n - seq.N_MIN]
    resolved_next = p_next <= lv[n + 1 - seq.N_MIN]
    est = seq.next_look_chance(n, d[:, :n].mean(1), d[:, :n].std(1, ddof=1), True)
    # among the open ones, the mean estimate and the simulated share agree within 3 points
    assert abs(est[open_now].mean() - resolved_next[open_now].mean()) < 0.03
    # and it ranks: open comparisons with the higher estimates resolve more often
    hi = est[open_now] > np.median(est[open_now])
    assert resolved_next[open_now][hi].mean() > 2 * resolved_next[open_now][~hi].mean()
