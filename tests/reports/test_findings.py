import math
from collections import defaultdict

import pytest
from scipy import stats

from tactile_tune.reports.findings import MAX_REPEATS, glove_findings, paired, repeats_needed, separated


def test_intervals_apart_are_resolved_and_overlapping_ones_are_not():
    diff, resolved, needed = separated([0.60, 0.62, 0.61], [0.40, 0.42, 0.41])
    assert resolved and needed is None and diff == pytest.approx(0.20)
    diff, resolved, needed = separated([0.50, 0.60, 0.55], [0.45, 0.55, 0.50])
    assert not resolved and diff == pytest.approx(0.05)
    # the count it names does resolve the observed difference, and one fewer does not
    spread = 2 * 0.05  # both samples have std 0.05
    assert stats.t.ppf(0.975, needed - 1) * spread / math.sqrt(needed) < 0.05
    assert stats.t.ppf(0.975, needed - 2) * spread / math.sqrt(needed - 1) >= 0.05


def test_one_repeat_resolves_nothing():
    assert separated([0.9], [0.1]) == pytest.approx((0.8, False, None))


def test_repeats_needed_edges():
    assert repeats_needed(0.0, 0.1) is None
    assert repeats_needed(0.1, math.nan) is None
    assert repeats_needed(1e-6, 1.0) == MAX_REPEATS + 1


def test_paired_differences():
    s, resolved, needed = paired([0.03, 0.04, 0.05])
    assert resolved and s["mean"] == pytest.approx(0.04)
    s, resolved, needed = paired([0.05, -0.04, 0.02])
    assert not resolved and needed > 3


def _groups(rows):
    g = defaultdict(lambda: defaultdict(list))
    for (study, value, epoch), metrics in rows.items():
        for m, vals in metrics.items():
            g[(study, value, epoch)][m].extend(vals)
    return g


def test_glove_findings_read_the_papers_comparisons():
    ok = {"val_top1": [0.8, 0.8, 0.8]}
    rows = {
        ("nframes", "1", 3): {"test_top1": [0.40, 0.41, 0.42], "test_cluster_top1": [0.40, 0.41, 0.42], **ok},
        ("nframes", "3", 3): {"test_top1": [0.55, 0.56, 0.57], "test_cluster_top1": [0.58, 0.60, 0.61], **ok},
        ("lr", "0.1", 1): {"test_top1": [0.10, 0.12, 0.11], "val_top1": [0.1, 0.1, 0.1]},
        ("lr", "0.001", 1): {"test_top1": [0.30, 0.32, 0.31], "val_top1": [0.5, 0.5, 0.5]},
        ("lr", "1e-06", 1): {"test_top1": [0.04, 0.03, 0.05], "val_top1": [0.04, 0.04, 0.04]},
        ("dropout", "0.1", 3): {"test_top1": [0.40, 0.50, 0.45], "val_top1": [0.7, 0.7, 0.7]},
        ("dropout", "0.4", 3): {"test_top1": [0.42, 0.52, 0.47], "val_top1": [0.8, 0.8, 0.8]},
        ("optimized", "before", 3): {"test_top1": [0.5, 0.5, 0.51], "val_top1": [0.7, 0.7, 0.7]},
        ("optimized", "after", 6): {"test_top1": [0.6, 0.61, 0.6], "val_top1": [0.8, 0.8, 0.8]},
        # the epochs study: one 6-epoch run per repeat, read at epochs 1 and 6
        ("epochs", "6", 1): {"test_top1": [0.2, 0.21, 0.2], "val_top1": [0.3, 0.3, 0.3]},
        ("epochs", "6", 6): {"test_top1": [0.5, 0.51, 0.5], "val_top1": [0.7, 0.7, 0.7]},
    }
    found = {(f.study, f.comparison): f for f in glove_findings(_groups(rows))}
    assert found[("epochs", "best by val, epoch 6, vs worst, epoch 1 (curve)")].resolved
    assert found[("nframes", "N=3 vs N=1")].resolved
    assert found[("lr", "best by val, 0.001, vs 0.1")].resolved
    assert found[("lr", "best by val, 0.001, vs 1e-06")].resolved
    cluster = found[("cluster", "N=3: cluster − random, paired")]
    assert cluster.resolved and cluster.difference == pytest.approx(0.0367, abs=1e-3)
    drop = found[("dropout", "best by val, 0.4, vs worst, 0.1")]
    assert not drop.resolved and drop.needed > 3 and "not resolved at this budget" in drop.verdict
    assert found[("optimized", "after vs before")].resolved
    assert all(len(f.row()) == 4 for f in found.values())


def test_an_lr_best_at_an_end_of_the_range_says_so():
    rows = {
        ("lr", v, 1): {"test_top1": [t] * 3, "val_top1": [t] * 3}
        for v, t in (("0.1", 0.3), ("0.001", 0.2), ("1e-06", 0.1))
    }
    found = glove_findings(_groups(rows))
    assert [f.comparison for f in found] == ["best by val is an end of the range, 0.1, vs 1e-06"]
