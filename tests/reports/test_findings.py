"""The findings test the paper's claims: planned comparisons, paired by seed, Holm within a study."""

from collections import defaultdict

import numpy as np
import pytest
from scipy import stats

from tactile_tune.reports import paper
from tactile_tune.reports.findings import SYNTHETIC_NOTE, glove_findings
from tactile_tune.reports.stats import holm_adjusted, repeats_for_power

SEEDS = [0, 1, 2]
SWING = [0.00, 0.08, -0.06]  # what each seed adds to every configuration of a study


def _groups(rows):
    """(study, value, epoch) -> metric -> per-repeat values, as ``collect`` gives them."""
    g = defaultdict(lambda: defaultdict(list))
    for (study, value, epoch), metrics in rows.items():
        for m, vals in metrics.items():
            g[(study, value, epoch)][m].extend(vals)
        g[(study, value, epoch)].setdefault("seed", list(SEEDS))
    return g


def cell(mean, jitter=None, val=0.5, **more):
    """Three repeats: mean + the seed's swing + a little noise of the cell's own (sd 1 point)."""
    if jitter is None:
        jitter = np.random.default_rng(round(mean * 1000)).normal(0, 0.01, 3)
    test = [mean + s + j for s, j in zip(SWING, jitter)]
    return {"test_top1": test, "val_top1": [val] * 3, **more}


def _found(rows, **kw):
    return {(f.study, f.comparison): f for f in glove_findings(_groups(rows), **kw)}


def test_each_study_states_the_papers_claim():
    rows = {
        ("nframes", "1", 3): cell(0.40, test_cluster_top1=[0.40, 0.48, 0.34]),
        ("nframes", "2", 3): cell(0.50, test_cluster_top1=[0.55, 0.64, 0.49]),
        ("nframes", "3", 3): cell(0.55, test_cluster_top1=[0.58, 0.66, 0.52]),
        ("lr", "0.1", 1): cell(0.10, val=0.9),  # best by validation: not what the claim compares
        ("lr", "0.001", 1): cell(0.30, val=0.1),
        ("lr", "1e-06", 1): cell(0.04),
        ("dropout", "0.1", 3): cell(0.50),
        ("dropout", "0.4", 3): cell(0.40),
        ("batch_size", "16", 3): cell(0.45),
        ("batch_size", "64", 3): cell(0.44, jitter=(0.02, -0.02, 0.0)),
        ("arch", "resnet18", 6): cell(0.50),
        ("arch", "resnet10_v1", 6): cell(0.49, jitter=(0.03, -0.03, 0.0)),
        ("optimized", "before", 3): cell(0.50),
        ("optimized", "after", 6): cell(0.60),
        # the epochs study: one 5-epoch run per repeat, read at epochs 1 and 5
        ("epochs", "5", 1): cell(0.20),
        ("epochs", "5", 5): cell(0.50),
    }
    found = _found(rows, synthetic=True)
    assert set(found) == {
        ("nframes", "N=2 vs N=1"),
        ("nframes", "N=3 vs N=1"),
        ("lr", "lr 0.001 vs lr 1e-06"),
        ("lr", "lr 0.001 vs lr 0.1"),
        ("dropout", "p 0.4 vs p 0.1"),
        ("batch_size", "batch 64 vs batch 16"),
        ("arch", "resnet10_v1 vs resnet18"),
        ("optimized", "after vs before"),
        ("epochs", "epoch 5 vs epoch 1"),
        ("cluster", "N=2: cluster − random, paired"),
        ("cluster", "N=3: cluster − random, paired"),
    }
    assert all(f.test.paired for f in found.values())  # every study's cells share their seeds
    assert found[("nframes", "N=3 vs N=1")].outcome == "supported"
    assert found[("lr", "lr 0.001 vs lr 0.1")].outcome == "supported"  # not the val pick, 0.1
    assert found[("epochs", "epoch 5 vs epoch 1")].outcome == "supported"
    assert found[("cluster", "N=2: cluster − random, paired")].outcome == "supported"
    drop = found[("dropout", "p 0.4 vs p 0.1")]
    want = np.mean(rows[("dropout", "0.4", 3)]["test_top1"]) - np.mean(rows[("dropout", "0.1", 3)]["test_top1"])
    assert drop.outcome == "contradicted" and drop.difference == pytest.approx(want)
    assert drop.verdict.startswith(f"contradicted: {100 * want:+.1f} [") and SYNTHETIC_NOTE in drop.verdict
    assert SYNTHETIC_NOTE not in _found(rows)[("dropout", "p 0.4 vs p 0.1")].verdict  # real data
    batch = found[("batch_size", "batch 64 vs batch 16")]
    assert batch.outcome == "not resolved" and batch.effect_source == "observed"
    assert batch.needed == repeats_for_power(batch.difference, batch.test.sd, True, family=1)
    assert f"repeats for 80% power at the observed {100 * batch.difference:+.1f}" in batch.verdict
    arch = found[("arch", "resnet10_v1 vs resnet18")]  # Table 2's own difference sizes the repeats
    table2 = (paper.GLOVE_TABLE_2["resnet10_v1"][0] - paper.GLOVE_TABLE_2["resnet18"][0]) / 100
    assert arch.outcome == "not resolved" and arch.effect == pytest.approx(table2)
    assert arch.needed == repeats_for_power(table2, arch.test.sd, True) and "the paper's +2.4" in arch.verdict
    assert all(len(f.row()) == 4 for f in found.values())


def test_pairs_are_matched_by_seed_not_by_position():
    # the same seeds in another order: each value must meet its own seed's partner
    rows = {("nframes", "1", 3): cell(0.40), ("nframes", "3", 3): cell(0.50)}
    g = _groups(rows)
    order = [2, 0, 1]
    g[("nframes", "3", 3)]["test_top1"] = [g[("nframes", "3", 3)]["test_top1"][i] for i in order]
    g[("nframes", "3", 3)]["seed"] = [SEEDS[i] for i in order]
    f = glove_findings(g)[0]
    a, b = (rows[("nframes", v, 3)]["test_top1"] for v in ("3", "1"))
    assert f.test.p == pytest.approx(stats.ttest_rel(a, b).pvalue)
    # the seed's swing is shared: pairing resolves what Welch's test would not
    assert f.resolved and stats.ttest_ind(a, b, equal_var=False).pvalue > 0.05


def test_without_seeds_the_test_is_welchs():
    g = _groups({("nframes", "1", 3): cell(0.40), ("nframes", "3", 3): cell(0.45)})
    for k in g:
        g[k]["seed"] = [None] * 3  # a record from before the seed was a param
    f = glove_findings(g)[0]
    a, b = g[("nframes", "3", 3)]["test_top1"], g[("nframes", "1", 3)]["test_top1"]
    assert not f.test.paired and f.test.p == pytest.approx(stats.ttest_ind(a, b, equal_var=False).pvalue)


def test_holm_runs_over_the_studys_family():
    rows = {("nframes", str(n), 3): cell(0.40 + 0.004 * n * n) for n in range(1, 9)}
    found = glove_findings(_groups(rows))
    nf = [f for f in found if f.study == "nframes"]
    # paper profile: N vs 1 for N = 2..8, and N = 7 against each of 2..6 and 8
    assert len(nf) == 13 and all(f.family == 13 for f in nf)
    assert [f.p_holm for f in nf] == pytest.approx(list(holm_adjusted([f.test.p for f in nf])))
    assert any(f.test.p <= 0.05 and not f.resolved for f in nf)  # resolved alone, not in the family
    assert [f.comparison for f in nf if f.comparison.startswith("N=7 vs")] == [
        f"N=7 vs N={n}" for n in (1, 2, 3, 4, 5, 6, 8)
    ]


def test_a_space_files_study_compares_each_point_with_its_first():
    rows = {
        ("mine", "lr=0.01,batch_size=32", 3): cell(0.30),
        ("mine", "lr=0.001,batch_size=32", 3): cell(0.50),
        ("mine", "lr=0.001,batch_size=64", 3): cell(0.30, jitter=(0.02, -0.02, 0.0)),
    }
    found = _found(rows, references={"mine": "lr=0.01,batch_size=32"})
    assert set(found) == {
        ("mine", "lr=0.001,batch_size=32 vs lr=0.01,batch_size=32 (reference)"),
        ("mine", "lr=0.001,batch_size=64 vs lr=0.01,batch_size=32 (reference)"),
    }
    better = found[("mine", "lr=0.001,batch_size=32 vs lr=0.01,batch_size=32 (reference)")]
    assert better.outcome == "differs" and not better.directed and better.test.paired
    assert found[("mine", "lr=0.001,batch_size=64 vs lr=0.01,batch_size=32 (reference)")].outcome == "not resolved"
    # without the file's first point (no space.yaml): the first in the table's order
    assert {f.comparison.split(" vs ")[1] for f in glove_findings(_groups(rows))} == {
        "lr=0.001,batch_size=32 (reference)"
    }


def test_one_repeat_resolves_nothing():
    g = _groups({("nframes", "1", 3): {"test_top1": [0.1]}, ("nframes", "2", 3): {"test_top1": [0.9]}})
    for k in g:
        g[k]["seed"] = [0]
    f = glove_findings(g)[0]
    assert not f.resolved and f.needed is None and "no test (one repeat)" in f.verdict
    assert np.isnan(f.p_holm)


@pytest.mark.parametrize(
    "text",
    [
        "trainable: glove\nname: mine\ngrid: {lr: [1.0e-2, 0.001], batch_size: [32, 64]}\n",
        'trainable = "glove"\nname = "mine"\n[grid]\nlr = [1e-2, 0.001]\nbatch_size = [32, 64]\n',
    ],
)
def test_a_space_files_reference_is_its_first_grid_point(tmp_path, text):
    from types import SimpleNamespace

    from tactile_tune.reports.glove import _references

    (tmp_path / "space.yaml").write_text(text)  # the file's text, logged under this name
    rec = SimpleNamespace(parent=None, artifact=lambda run, path: tmp_path / path, tag=lambda key: "mine")
    assert _references(rec) == {"mine": "lr=0.01,batch_size=32"}  # spelled as the trial's value
    (tmp_path / "space.yaml").unlink()
    assert _references(rec) == {}  # a built-in sweep has no space file


def _paired_rows(diffs, base=0.40):
    """The nframes study, N=2 against N=1 with these per-repeat differences (one seed each)."""
    n = len(diffs)
    seeds = list(range(n))
    one = [base + 0.01 * s for s in seeds]
    two = [a + d for a, d in zip(one, diffs)]
    return {
        ("nframes", "1", 3): {"test_top1": one, "test_cluster_top1": one, "seed": seeds},
        ("nframes", "2", 3): {"test_top1": two, "test_cluster_top1": two, "seed": seeds},
    }


def test_a_raced_sweep_is_judged_by_the_sequential_rule_and_says_its_stop():
    from tactile_tune.reports.findings import glove_findings

    stop = [{"study": "nframes", "comparison": "N=2 vs N=1", "reason": "budget"}]
    racing = {"n_min": 3, "n_max": 10, "end": "interrupted", "stops": stop}
    # Three repeats that the fixed rule resolves (p ~ 0.01) but the sequential rule, which has
    # spent almost nothing of its 5% at the first look, does not while the race may go on ...
    rows = _paired_rows([0.050, 0.060, 0.055])
    fixed = {f.comparison: f for f in glove_findings(rows)}["N=2 vs N=1"]
    raced = {f.comparison: f for f in glove_findings(rows, racing=racing)}["N=2 vs N=1"]
    assert fixed.resolved and fixed.outcome == "supported"
    assert not raced.resolved and raced.outcome == "not resolved"
    assert "sequential rule; 3 repeats, stopped: budget (interim: the race was interrupted)" in raced.verdict
    assert raced.data()["rule"] == "sequential" and raced.data()["stopped"] == "budget"
    # ... and does once the race has ended: its last look spends the level left, as the fixed design
    for end in ("budget", "done"):
        closed = {f.comparison: f for f in glove_findings(rows, racing=racing | {"end": end})}["N=2 vs N=1"]
        assert closed.resolved and closed.outcome == "supported" and "interim" not in closed.verdict
    # a difference the fixed rule leaves open stays open at the close-out
    rows_open = _paired_rows([0.050, -0.02, 0.055])
    assert not {f.comparison: f for f in glove_findings(rows_open, racing=racing | {"end": "budget"})}[
        "N=2 vs N=1"
    ].resolved
    # With ten clear repeats it resolves, in the claim's direction.
    rows = _paired_rows([0.05 + 0.002 * (i % 3) for i in range(10)])
    racing["stops"][0]["reason"] = "resolved"
    raced = {f.comparison: f for f in glove_findings(rows, racing=racing)}["N=2 vs N=1"]
    assert raced.resolved and raced.outcome == "supported" and raced.data()["repeats"] == 10


def test_a_comparison_the_budget_never_reached_is_listed_not_dropped():
    """A study none of whose trials ran has no group, so no finding: ``unreached`` gives it a
    row from racing.json's stops, 'not run: budget', and leaves the studies that ran alone."""
    from tactile_tune.reports.findings import NOT_RUN, glove_findings, unreached

    stops = [
        {"study": "nframes", "comparison": "N=2 vs N=1", "reason": "resolved"},
        {"study": "optimized", "comparison": "after vs before", "reason": NOT_RUN},
        {"study": "epochs", "comparison": "epoch 5 vs epoch 1", "reason": NOT_RUN},
    ]
    racing = {"n_min": 3, "n_max": 10, "end": "budget", "stops": stops}
    findings = glove_findings(_paired_rows([0.050, 0.060, 0.055]), racing=racing)
    rows = unreached(findings, racing)
    assert [(r["study"], r["comparison"]) for r in rows] == [
        ("optimized", "after vs before"),
        ("epochs", "epoch 5 vs epoch 1"),
    ]
    assert all(r["stopped"] == NOT_RUN and r["repeats"] == 0 and not r["resolved"] for r in rows)
    # a study that ran, even short of its first pass, keeps its own row and is not listed again
    stops[0]["reason"] = NOT_RUN
    assert [r["study"] for r in unreached(findings, racing)] == ["optimized", "epochs"]
    assert unreached(findings, None) == []  # a sweep of fixed repeats runs every trial it plans


def test_the_3x3_reading_of_resnet18_is_sized_by_the_papers_resnet18_row():
    from tactile_tune.reports.findings import _paper_diff

    assert _paper_diff("arch", "resnet18_3x3") == _paper_diff("arch", "resnet18") == pytest.approx(0.02427)
    assert _paper_diff("arch", "resnet50_3x3") is None and _paper_diff("lr", "resnet18") is None
