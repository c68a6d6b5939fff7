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
from tactile_tune.reports.stats import ALPHA, holm, power, resolved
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
    rounded up; and ``final_power``, the lower bound futility uses."""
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
                "bound": float(seq.final_power(EFFECT, sd, paired, open_comparisons=k - 1)),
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
        # the futility bound holds
        assert r["adaptive"] >= r["bound"] - 2 * se, (key, r)
        # The fixed design's power at N_MAX itself is not reached: no rule that may stop earlier can
        # beat the t-test on all N_MAX repeats (the most powerful scale-invariant test on them).
        # O'Brien-Fleming spending keeps the loss small; measured at most 4 points.
        assert r["adaptive"] >= r["fixed"] - 0.05, (key, r)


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
    assert not seq.resolved(a[..., :2], b[..., :2], True).any()  # no look before N_MIN repeats
    # a constant nonzero difference has no spread: resolved, as stats.compare_paired says
    ones = np.ones((1, 1, 4))
    assert seq.resolved(ones, ones * 0.5, True).all() and not seq.resolved(ones, ones, True).any()


# -- futility and the value of one more repeat ----------------------------------------------------------


def test_final_power_is_stats_power_at_the_last_looks_level():
    for paired in (True, False):
        level = seq.nominal_levels(ALPHA / 3, paired)[-1]
        got = float(seq.final_power(0.8, 1.0, paired, open_comparisons=3))
        assert got == pytest.approx(power(seq.N_MAX, 0.8, 1.0, paired, alpha=level))


def test_futility():
    sd = 1.0
    assert seq.futile(0.05, sd, True)  # a tiny effect cannot reach 80% within 10 repeats
    assert not seq.futile(2.0, sd, True)
    assert seq.futile(0.0, sd, False)
    # the same effect: futile unpaired, not paired, and futile in a large family of open comparisons
    assert seq.futile(1.2, sd, False) and not seq.futile(1.2, sd, True)
    assert not seq.futile(1.3, sd, True, open_comparisons=1) and seq.futile(1.3, sd, True, open_comparisons=7)
    assert not seq.futile(np.nan, sd, True)  # no evidence yet
    effects = np.linspace(0, 3, 31)
    pw = seq.final_power(effects, sd, True)
    assert np.all(np.diff(pw) > -1e-6) and pw[0] < 0.05 and pw[-1] > 0.99  # scipy's nct: 1e-9 of noise
    assert seq.futile(effects, sd, True).tolist() == (pw < 0.8).tolist()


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
