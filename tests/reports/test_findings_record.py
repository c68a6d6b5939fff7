"""The findings read from a recorded store (tests/recorded_store.py): the seeds come back from
each run's params, and every verdict is the paired t-test of the runs that share a seed."""

import pytest
from scipy import stats

from tactile_tune.reports.findings import glove_findings
from tactile_tune.reports.glove_tables import collect
from tactile_tune.reports.record import open_sweep
from tactile_tune.reports.stats import holm_adjusted
from tests.recorded_store import glove_store


def test_findings_pair_the_recorded_runs_by_seed(tmp_path):
    store = glove_store(tmp_path / "store", {"nf": ("nframes", ["1", "2", "3"])}, repeats=3)
    with open_sweep(store.uri, "nf") as rec:
        found = glove_findings(collect(rec.client, rec.finished), rec.synthetic)
        by = {}  # value -> seed -> (test top-1, cluster top-1), straight from the runs
        for run in rec.finished:
            p, m = run.data.params, run.data.metrics
            by.setdefault(p["value"], {})[p["seed"]] = (m["test_top1"], m["test_cluster_top1"])
    seeds = sorted(by["1"])
    nf = [f for f in found if f.study == "nframes"]
    assert [f.comparison for f in nf] == ["N=2 vs N=1", "N=3 vs N=1"]
    want = [stats.ttest_rel([by[v][s][0] for s in seeds], [by["1"][s][0] for s in seeds]).pvalue for v in "23"]
    assert [f.test.p for f in nf] == pytest.approx(want)
    assert all(f.test.paired and f.test.n == 3 and f.family == 2 for f in nf)
    assert [f.p_holm for f in nf] == pytest.approx(list(holm_adjusted(want)))
    cl = [f for f in found if f.study == "cluster"]
    assert [f.comparison for f in cl] == ["N=2: cluster − random, paired", "N=3: cluster − random, paired"]
    for f, v in zip(cl, "23"):
        assert f.test.p == pytest.approx(stats.ttest_rel(*zip(*(by[v][s][::-1] for s in seeds))).pvalue)
