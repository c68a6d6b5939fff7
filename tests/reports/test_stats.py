import math

import numpy as np
import pytest
from scipy import stats

from tactile_tune.reports.stats import (
    MAX_REPEATS,
    compare_paired,
    compare_summaries,
    compare_unpaired,
    fmt_cell,
    fmt_pct,
    fmt_short,
    holm,
    holm_adjusted,
    power,
    repeats_for_power,
    summarize,
)


def test_t_interval_by_hand():
    s = summarize([0.70, 0.80, 0.90])
    assert s["n"] == 3 and s["mean"] == pytest.approx(0.8)
    assert s["std"] == pytest.approx(0.1)
    assert s["ci95"] == pytest.approx(stats.t.ppf(0.975, 2) * 0.1 / math.sqrt(3))  # 4.303 * 0.0577
    assert fmt_cell(s) == "80.0 ± 10.0 [55.2, 104.8]"
    assert fmt_short(s) == "80.0 ±24.8"


def test_missing_and_single_values():
    assert summarize([None, float("nan")])["n"] == 0
    one = summarize([0.5, None])
    assert one["n"] == 1 and math.isnan(one["ci95"])
    assert fmt_cell(one) == "50.0 (n=1)"


def test_one_family_of_cells():
    two = summarize([0.70, 0.90])  # t(0.975, 1) * 0.141 / sqrt(2) = 1.27: a wide interval
    assert fmt_pct(0.801) == "80.1" and fmt_pct(0.023, signed=True) == "+2.3" and fmt_pct(None) == "—"
    assert fmt_cell(two) == "80.0 ± 14.1 [-47.1, 207.1]"
    assert fmt_cell(two, spread=False) == "80.0 [-47.1, 207.1]"
    assert fmt_short(two, signed=True) == "+80.0 ±127.1"


def test_cells_of_no_value_and_of_one():
    none, one = summarize([]), summarize([0.5])
    assert fmt_cell(none) == fmt_short(none) == fmt_cell(none, spread=False) == "—"
    assert fmt_cell(one, spread=False) == fmt_short(one) == "50.0 (n=1)"
    assert fmt_short(one, mark_single=False) == "50.0"
    assert fmt_short(summarize([-0.05]), signed=True, mark_single=False) == "-5.0"


# -- the tests of a difference, Holm, power: against hand computations and textbook values --------


def test_welch_by_hand():
    a, b = [0.60, 0.70, 0.80], [0.40, 0.42, 0.44, 0.46]
    t = compare_unpaired(a, b)
    va, vb = np.var(a, ddof=1) / 3, np.var(b, ddof=1) / 4  # 0.01/3, 0.000667/4
    se = math.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / 2 + vb**2 / 3)  # Welch-Satterthwaite: about 2.2, not 5
    assert not t.paired and t.diff == pytest.approx(0.70 - 0.43)
    assert df == pytest.approx(2.20, abs=0.005)
    assert t.p == pytest.approx(2 * stats.t.sf(0.27 / se, df))
    half = stats.t.ppf(0.975, df) * se
    assert (t.lo, t.hi) == pytest.approx((0.27 - half, 0.27 + half))
    # the same from two summaries (compare's two sweeps)
    s = compare_summaries(summarize(a), summarize(b))
    assert (s.diff, s.lo, s.hi, s.p) == pytest.approx((t.diff, t.lo, t.hi, t.p))


def test_paired_is_the_t_test_of_the_differences():
    a, b = [0.50, 0.61, 0.72, 0.58], [0.47, 0.57, 0.70, 0.53]  # b shares a's repeat-to-repeat swing
    t = compare_paired(zip(a, b))
    d = np.subtract(a, b)
    assert t.paired and t.n == 4 and t.sd == pytest.approx(d.std(ddof=1))
    assert t.p == pytest.approx(stats.ttest_1samp(d, 0).pvalue)
    assert t.p < 0.05 < 0.5 < compare_unpaired(a, b).p  # the pairs take out the shared swing
    assert compare_paired([(0.5, 0.4), (0.6, None)]).n == 1  # a pair with a missing side is left out
    assert math.isnan(compare_paired([(0.5, 0.4)]).p)


def test_one_value_on_a_side_has_no_test():
    assert math.isnan(compare_unpaired([0.5], [0.4, 0.5]).p)
    assert math.isnan(compare_summaries(summarize([0.5]), summarize([0.4, 0.5])).p)


def test_holm_by_hand():
    # m = 3: 0.010 <= 0.05/3 rejects; 0.030 > 0.05/2 stops, so 0.040 is kept too
    assert holm([0.040, 0.010, 0.030]).tolist() == [False, True, False]
    # 0.001 <= 0.0167, 0.020 <= 0.025, 0.045 <= 0.05: all three
    assert holm([0.045, 0.001, 0.020]).tolist() == [True, True, True]
    # a NaN (an undefined test) counts in m and is never rejected: 0.03 > 0.05/2
    assert holm([0.03, math.nan]).tolist() == [False, False]
    assert holm([[0.01, 0.02], [0.5, 0.001]]).tolist() == [[True, True], [False, True]]  # per row
    assert holm([]).tolist() == []


def test_power_matches_the_textbook_tables():
    # Cohen's d = 1 at alpha 0.05, two-sided: 17 per group for 80% (two-sample), 10 for one sample
    assert power(17, 1.0, 1.0, paired=False) == pytest.approx(0.807, abs=0.002)
    assert power(10, 1.0, 1.0, paired=True) == pytest.approx(0.803, abs=0.002)
    assert repeats_for_power(1.0, 1.0, paired=False) == 17
    assert repeats_for_power(1.0, 1.0, paired=True) == 10
    # a family of 3 tests the first at 0.05/3: more repeats
    assert repeats_for_power(1.0, 1.0, paired=True, family=3) > 10
    assert repeats_for_power(0.0, 1.0, paired=True) is None
    assert repeats_for_power(1e-6, 1.0, paired=True) == MAX_REPEATS + 1
    # where scipy's noncentral t has a NaN tail: the power is still a number, next to 1
    assert power(10, 1.5, 0.2**0.5 * 2**0.5, paired=True, alpha=0.015) == pytest.approx(0.9999, abs=1e-4)


def test_holm_adjusted_p_decides_as_holm_does():
    p = [0.040, 0.010, 0.030, math.nan]
    adj = holm_adjusted(p)
    # sorted 0.010, 0.030, 0.040 (NaN last, m = 4): 4 x 0.010, max(0.04, 3 x 0.03), max(0.09, 2 x 0.04)
    assert adj[:3] == pytest.approx([0.09, 0.04, 0.09]) and math.isnan(adj[3])
    rng = np.random.default_rng(0)
    many = rng.uniform(0, 0.1, (500, 5))
    assert ((holm_adjusted(many) <= 0.05) == holm(many)).all()


def test_the_verdict_of_a_row():
    from tactile_tune.reports.stats import ALPHA, is_resolved, verdict

    assert is_resolved(ALPHA) and not is_resolved(ALPHA + 1e-9) and not is_resolved(float("nan"))
    assert verdict(0.01, +2.0, directed=True) == "supported"
    assert verdict(0.01, -2.0, directed=True) == "contradicted"
    assert verdict(0.01, -2.0, directed=False) == "differs"
    assert verdict(0.2, +2.0, directed=True) == "not resolved"
    assert verdict(float("nan"), +2.0, directed=True) == "not resolved"


def test_the_bootstrap_draws_units_with_replacement_from_its_seed():
    from tactile_tune.reports.stats import bootstrap, percentile_interval

    x = np.array([1.0, 2.0, 3.0, 10.0])
    means = bootstrap(lambda idx: x[idx].mean(), len(x), 500, seed=7)
    assert means == bootstrap(lambda idx: x[idx].mean(), len(x), 500, seed=7)  # the same draws
    assert means != bootstrap(lambda idx: x[idx].mean(), len(x), 500, seed=8)
    assert len(means) == 500 and min(means) >= 1.0 and max(means) <= 10.0
    lo, hi = percentile_interval(means)
    assert lo < x.mean() < hi and lo in means and hi in means  # quantiles that occur
    assert percentile_interval([1.0, 2.0, math.inf] * 100) == (1.0, math.inf)
