import math

import pytest
from scipy import stats

from tactile_tune.reports.stats import fmt_cell, fmt_pct, fmt_short, summarize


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
