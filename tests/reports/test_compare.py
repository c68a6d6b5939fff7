"""compare's verdicts: Welch's test of B against A per row, Holm within a study and metric."""

import math

from scipy import stats

from tactile_tune.reports.compare import verdicts
from tactile_tune.reports.stats import repeats_for_power, summarize

A = [0.50, 0.52, 0.48]


def test_welch_decides_each_row():
    far, near = [0.70, 0.72, 0.68], [0.53, 0.55, 0.51]
    rows = [(("lr", "0.1", 1), "test_top1", summarize(A), summarize(far))]
    rows.append((("dropout", "0.4", 3), "test_top1", summarize(A), summarize(near)))  # its own family
    got = verdicts(rows)
    assert stats.ttest_ind(far, A, equal_var=False).pvalue < 0.05 and got[0] == "yes"
    p = stats.ttest_ind(near, A, equal_var=False).pvalue
    assert p > 0.05
    n = repeats_for_power(0.03, 0.02, paired=False)  # both sides have sd 0.02
    assert got[1] == f"no (~{n} repeats)"


def test_holm_runs_over_a_studys_rows_of_one_metric():
    b = [0.55, 0.57, 0.53]  # alone: Welch's p about 0.03
    alone = stats.ttest_ind(b, A, equal_var=False).pvalue
    assert 0.025 < alone < 0.05
    one = [(("lr", "0.1", 1), "test_top1", summarize(A), summarize(b))]
    assert verdicts(one) == ["yes"]
    # a second row of the same study and metric halves the first one's level: no longer resolved
    two = [*one, (("lr", "0.001", 1), "test_top1", summarize(A), summarize(A))]
    assert verdicts(two)[0].startswith("no")
    # the same row under another metric is another family
    other = [*one, (("lr", "0.001", 1), "test_top3", summarize(A), summarize(A))]
    assert verdicts(other)[0] == "yes"


def test_one_repeat_has_no_test():
    assert verdicts([(("lr", "0.1", 1), "test_top1", summarize([0.5]), summarize(A))]) == ["n/a"]
    same = verdicts([(("lr", "0.1", 1), "test_top1", summarize(A), summarize(A))])
    assert same == ["no"] and not math.isnan(stats.ttest_ind(A, A).pvalue)
