"""The n-shot report's tables and factors on hand-made per-split rows (no Ray, no MLflow)."""

import csv
import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import stats

from tactile_tune.reports import nshot
from tactile_tune.reports.nshot import (
    crossing,
    efficiency_factor,
    protocol_runs,
    split_curves,
    strength_points,
    table_one,
    table_two,
    table_two_header,
)
from tactile_tune.reports.record import SweepRecord
from tactile_tune.reports.stats import holm_adjusted
from tactile_tune.tracking.store import TAG


def _splits(acc, methods, shots, runs=2, spread=0.02, n_splits=3):
    """split -> (run id, rows): ``acc(method, n, split)`` plus +-spread over the runs."""
    out = {}
    for i in range(n_splits):
        rows = []
        for m in methods:
            for n in shots:
                for r in range(runs):
                    a = acc(m, n, i) + (spread if r % 2 else -spread)
                    rows.append(("method", m, n, r, 1.0, a))
        out[i] = (f"run{i}", rows)
    return out


def _flat(m, n, i):
    return {"OL-mean": 0.70, "OL": 0.68, "NN": 0.66, "NK": 0.30}[m] + 0.01 * n + 0.1 * (i - 1)


def _cells(splits):
    return {(r["method"], r["shots"]): r for r in table_one(splits)}


def test_table_two_has_every_n_beside_the_papers_at_the_same_n():
    splits = _splits(_flat, ["OL-mean", "NK"], [1, 5, 10])
    rows, data, hard, easy = table_two(splits, _cells(splits), "OL-mean", [1, 5, 10])
    assert table_two_header([1, 5, 10]) == [
        "task",
        "method",
        "n=1",
        "paper n=1",
        "n=5",
        "paper n=5",
        "n=10",
        "paper n=10",
    ]
    assert (hard, easy) == (0, 2)
    assert [r[:2] for r in rows] == [
        ["hard (split 0)", "OL-mean"],
        ["hard (split 0)", "NK"],
        ["easy (split 2)", "OL-mean"],
        ["easy (split 2)", "NK"],
        ["mean", "OL-mean"],
        ["mean", "NK"],
    ]
    # the paper's whole Table II, each in its own column: NK's sigma_R is 4.3 hard and easy at n=1
    assert rows[0][3::2] == ["56.0 (5.5)", "75.1 (2.9)", "80.8 (2.1)"]
    assert rows[1][3::2] == ["26.3 (4.3)", "43.8 (3.5)", "53.4 (5.2)"]
    assert rows[3][3::2] == ["43.7 (4.3)", "77.0 (3.6)", "89.8 (2.6)"]
    assert rows[5][3::2] == ["33.8 (5.3)", "57.0 (5.1)", "68.7 (3.4)"]
    # ours: split 0's OL-mean at n=5 is 0.70 + 0.05 - 0.1, runs +-0.02 (std of two runs 0.0283)
    assert rows[0][4] == "65.0 (2.8)"
    mean_nk_10 = next(d for d in data if d["task"] == "mean" and d["method"] == "NK" and d["shots"] == 10)
    assert mean_nk_10["mean"] == pytest.approx(0.40) and mean_nk_10["paper_sigmaR"] == pytest.approx(0.034)


def test_table_two_compares_only_the_same_n_and_names_the_method():
    splits = _splits(_flat, ["OL", "NK"], [1, 2])
    rows, _, _, _ = table_two(splits, _cells(splits), "OL", [1, 2])
    assert table_two_header([1, 2]) == ["task", "method", "n=1", "paper n=1", "n=2", "paper n=2"]
    assert [r[1] for r in rows] == ["OL", "NK"] * 3
    for r in rows:
        assert r[5] == "—"  # the paper has no n=2
        if r[1] == "OL":
            assert r[3] == "—"  # nor OL in Table II: never OL-mean's numbers beside another method
    assert rows[1][3] == "26.3 (4.3)"


def test_table_two_section_title_names_the_reference_method():
    splits = _splits(_flat, ["OL", "NK"], [2, 5])
    section, _, _ = nshot._table_ii(splits, _cells(splits), "OL", [2, 5])
    assert section.title.startswith("Table II: the hardest and the easiest split by OL at n=2, OL and NK")
    assert "OL-mean" not in " ".join(section.tables[0].header)
    assert [r[3] for r in section.tables[0].rows] == ["—", "—", "—", "—", "—", "—"]


GRID = [1, 2, 5, 10, 20, 40, 80]


def _curves(ol, nk, offsets=(0.0,)):
    """Splits whose curves are ``ol``/``nk`` shifted by each offset."""
    return GRID, {
        "OL-mean": np.array([[ol(n) + o for n in GRID] for o in offsets]),
        "NK": np.array([[nk(n) + o for n in GRID] for o in offsets]),
    }


def _log_line(at: float, n0: float, slope: float = 0.1):
    """A curve straight in log n that passes ``at`` at n = n0."""
    return lambda n: at + slope * math.log(n / n0)


def test_crossing_interpolates_in_log_n_and_bounds():
    curve = {1: 0.2, 10: 0.3, 20: 0.4}
    # halfway between 10 and 20 in accuracy is their geometric mean in n, not 15
    assert crossing(curve, 0.35) == (pytest.approx(math.sqrt(200)), "")
    # a curve straight in log n is read back exactly between grid points
    line = _log_line(0.35, 15.0)
    assert crossing({n: line(n) for n in GRID}, 0.35) == (pytest.approx(15.0), "")
    assert crossing({n: line(n) for n in GRID}, line(33.0)) == (pytest.approx(33.0), "")
    assert crossing(curve, 0.5) == (20.0, ">")
    assert crossing(curve, 0.1) == (1.0, "≤")


def test_the_one_shot_factor_and_its_bootstrap_interval():
    # NK, straight in log n, reaches 1-shot OL-mean's 0.35 at n = 15
    ns, curves = _curves(lambda n: 0.345 + 0.005 * n, _log_line(0.35, 15.0), offsets=(0.0,) * 5)
    f = efficiency_factor(ns, curves, "1-shot")
    assert (f.value, f.bound, f.lo, f.hi) == (pytest.approx(15.0), "", pytest.approx(15.0), pytest.approx(15.0))
    # splits that differ: OL-mean and NK shift together, so the factor moves little; NK alone shifting does
    ns, curves = _curves(lambda n: 0.35, _log_line(0.35, 15.0), offsets=(-0.02, -0.01, 0.0, 0.01, 0.02))
    curves["NK"] = curves["NK"] + np.array([[0.03], [0.015], [0.0], [-0.015], [-0.03]])
    f = efficiency_factor(ns, curves, "1-shot")
    assert f.value == pytest.approx(15.0) and f.lo < 15.0 < f.hi and f.resamples == nshot.BOOTSTRAP
    assert efficiency_factor(ns, curves, "1-shot") == f  # a fixed seed: the same interval each time
    assert f.text().startswith("15x (95% CI ")


def test_a_factor_nk_never_reaches_is_a_lower_bound():
    ns, curves = _curves(lambda n: 0.60, lambda n: 0.20 + 0.003 * n, offsets=(-0.01, -0.005, 0.0, 0.005, 0.01))
    f = efficiency_factor(ns, curves, "1-shot")
    assert (f.value, f.bound) == (80.0, ">") and math.isinf(f.hi)
    assert f.text() == "> 80x (95% CI > 80x to > 80x)"
    f = efficiency_factor(ns, curves, "10-shot")
    assert f.text().startswith("> 8x")


def test_the_ninety_percent_factor_needs_both_curves_there():
    # OL-mean = 0.8 + 0.01 n reaches 0.9 at n = 10; NK = 0.5 + 0.005 n at n = 80: 8x
    ns, curves = _curves(lambda n: 0.80 + 0.01 * n, lambda n: 0.50 + 0.005 * n, offsets=(0.0,) * 5)
    f = efficiency_factor(ns, curves, "90%")
    assert (f.value, f.bound) == (pytest.approx(8.0), "")
    # NK short of 90%: a lower bound; OL-mean short of it: no factor at all
    ns, curves = _curves(lambda n: 0.80 + 0.01 * n, lambda n: 0.50 + 0.004 * n, offsets=(0.0,) * 5)
    f = efficiency_factor(ns, curves, "90%")
    assert (f.value, f.bound) == (pytest.approx(8.0), ">") and f.text().startswith("> 8x (95% CI beyond the grid")
    ns, curves = _curves(lambda n: 0.80, lambda n: 0.95, offsets=(0.0,) * 5)
    assert efficiency_factor(ns, curves, "90%") is None


def test_too_few_splits_have_no_interval():
    ns, curves = _curves(lambda n: 0.35, _log_line(0.35, 15.0))
    f = efficiency_factor(ns, curves, "1-shot")
    assert f.resamples == 0 and f.text() == "15x (1 split: too few for an interval)"
    # two splits resample to three distinct means: no interval either, below MIN_BOOTSTRAP_SPLITS
    ns, curves = _curves(lambda n: 0.35, _log_line(0.35, 15.0), offsets=(-0.01, 0.01))
    f = efficiency_factor(ns, curves, "1-shot")
    assert nshot.MIN_BOOTSTRAP_SPLITS > 2 and f.text() == "15x (2 splits: too few for an interval)"


def test_split_curves_keep_the_grid_every_split_has():
    splits = _splits(_flat, ["OL-mean", "NK", "NN"], [1, 5, 10], n_splits=2)
    splits[1][1].extend([("method", "NK", 20, 0, 1.0, 0.5)])  # one split's extra n is not on the curve
    ns, curves = split_curves(splits)
    assert ns == [1, 5, 10] and set(curves) == {"OL-mean", "NK"} and curves["NK"].shape == (2, 3)
    assert curves["OL-mean"][0, 0] == pytest.approx(0.61)


def _run(study, split=0, metrics=None):
    return SimpleNamespace(
        data=SimpleNamespace(tags={} if study is None else {f"{TAG}study": study}, metrics=metrics or {}, params={})
    )


def _rec(runs, search=False):
    return SimpleNamespace(
        finished=runs, parent=SimpleNamespace(data=SimpleNamespace(tags={f"{TAG}search": "{}"} if search else {}))
    )


def test_tables_use_the_transfer_runs_and_the_efficiency_section_its_own():
    old, transfer, eff = _run(None), _run("transfer"), _run("efficiency")
    rec = _rec([old, transfer, eff])
    assert protocol_runs(rec) == [old, transfer]
    assert protocol_runs(rec, "efficiency") == [eff]
    best = _run("best")
    assert protocol_runs(_rec([_run("search"), best], search=True)) == [best]


def _strength_rows(default=True):
    rows = [("s_factor", "OL-mean", 1, r, f, a) for r in range(2) for f, a in ((0.1, 0.5), (1.0, 0.7), (10.0, 0.6))]
    if default:
        rows += [("s_default", "OL-mean", 1, 0, 0.01, 0.40), ("s_default", "OL-mean", 1, 1, 1.0, 0.60)]
    return {0: ("run0", rows)}


def test_the_default_strength_marker_sits_at_the_geometric_mean(tmp_path):
    curve, default = strength_points(_strength_rows())
    assert curve == {0.1: pytest.approx(0.5), 1.0: pytest.approx(0.7), 10.0: pytest.approx(0.6)}
    assert default == (pytest.approx(0.1), pytest.approx(0.5))
    rec = _rec([_run("transfer", metrics={"knowledge_l2": 3e-3})])
    section = nshot._strength(rec, _strength_rows(), tmp_path / "s.png")
    text = " ".join(section.text)
    assert "Green cross" in text and "0.1x the computed s" in text and "l2 = 0.003" in text
    assert (tmp_path / "s.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_no_default_rows_no_marker(tmp_path):
    assert strength_points(_strength_rows(default=False))[1] is None
    section = nshot._strength(_rec([_run("transfer")]), _strength_rows(default=False), tmp_path / "s.png")
    assert "Green cross" not in " ".join(section.text) and "l2 =" not in " ".join(section.text)


def test_the_efficiency_section_says_its_source_and_the_papers_factors(tmp_path):
    def acc(m, n, i):
        return {"OL-mean": 0.345 + 0.005 * n, "NK": _log_line(0.35, 15.0)(n)}[m] + 0.01 * (i - 2)

    splits = _splits(acc, ["OL-mean", "NK"], GRID, n_splits=5)
    section = nshot._efficiency(splits, False, tmp_path / "curve.png")
    text = section.text
    assert "the transfer runs' OL-mean and NK (no efficiency study in this sweep; n in 1..80 (7 values))" in text[0]
    assert "interpolated linearly in log n" in text[0]  # as crossing() reads n off the curves
    assert text[1].startswith("NK's n to reach OL-mean's 1-shot accuracy, over 1: 15x (95% CI ")
    assert text[1].endswith("the paper: about 15x.")
    assert text[3].startswith("NK's n over OL-mean's n, each where it first reaches 90%: not computed")
    assert (tmp_path / "curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    own = nshot._efficiency(splits, True, tmp_path / "curve.png").text[0]
    assert own.startswith("From the efficiency study (5 class split(s), n in 1..80")


def test_the_efficiency_section_without_nk():
    splits = _splits(_flat, ["OL-mean", "OL"], [1, 5])
    assert nshot._efficiency(splits, False, None).text == [
        "The sample-efficiency study needs OL-mean and NK in the same sweep."
    ]


class _Record(SweepRecord):
    """A sweep record whose artifacts are files in a folder (the report's store access, not under test)."""

    def __init__(self, folder, runs):
        parent = SimpleNamespace(
            info=SimpleNamespace(status="FINISHED", run_id="p1", run_name="s1"),
            data=SimpleNamespace(tags={f"{TAG}sweep": "s1", f"{TAG}data": "synthetic", f"{TAG}state": "finished"}),
        )
        super().__init__("sqlite:///x.db", None, "0", "nshot", parent, runs)
        self.folder = folder

    def artifact(self, run, path):
        return self.folder / run.info.run_id / path


def _record(tmp_path, studies):
    """One finished run per (study, split, rows); each with its accuracies.csv and task features."""
    runs = []
    for k, (study, split, rows) in enumerate(studies):
        run_id = f"r{k}"
        d = tmp_path / run_id
        d.mkdir(parents=True)
        with open(d / "accuracies.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["kind", "method", "shots", "run", "s_factor", "accuracy"])
            w.writerows(rows)
        rng = np.random.default_rng(k)
        np.savez(
            d / "task_features.npz",
            features=rng.normal(size=(24, 4)),
            labels=np.arange(24) % 6,
            classes=np.array(list("abcdef")),
        )
        tags = {f"{TAG}outcome": "completed", **({f"{TAG}study": study} if study else {})}
        runs.append(
            SimpleNamespace(
                info=SimpleNamespace(status="FINISHED", run_id=run_id, run_name=run_id),
                data=SimpleNamespace(tags=tags, params={"split": str(split)}, metrics={}),
            )
        )
    return _Record(tmp_path, runs)


def test_the_report_keeps_the_transfer_and_efficiency_runs_apart(tmp_path):
    transfer = _splits(_flat, ["OL-mean", "NK"], [1, 5], n_splits=2)
    eff = _splits(
        lambda m, n, i: {"OL-mean": 0.345 + 0.005 * n, "NK": 0.20 + 0.01 * n}[m], ["OL-mean", "NK"], GRID, n_splits=2
    )
    rec = _record(
        tmp_path / "store",
        [
            *(("transfer" if i else None, i, rows) for i, (_, rows) in transfer.items()),
            *(("efficiency", i, rows) for i, (_, rows) in eff.items()),
        ],
    )
    report, summary = nshot.build(rec, tmp_path / "out")
    titles = [s.title for s in report.sections]
    assert titles[:4] == [
        "Table I: 6-way n-shot accuracy",
        "Table I: which method differences are resolved",
        "Table II: the hardest and the easiest split by OL-mean at n=1, OL-mean and NK",
        "Sample efficiency (paper section IV-D)",
    ]
    table1 = report.sections[0].tables[0]
    assert table1.header == ["method", "n=1", "n=5", "paper n=1/5/10"]  # no efficiency n leaks in
    assert {(d["method"], d["shots"], d["tasks"]) for d in table1.data} == {
        (m, n, 4) for m in ("OL-mean", "NK") for n in (1, 5)
    }
    assert report.sections[3].text[0].startswith("From the efficiency study (2 class split(s), n in 1..80")
    assert "15x" in report.sections[3].text[1]
    # an efficiency study alone still gives its section
    only = _record(tmp_path / "only", [("efficiency", i, rows) for i, (_, rows) in eff.items()])
    report, summary = nshot.build(only, tmp_path / "out2")
    assert [s.title for s in report.sections] == ["Sample efficiency (paper section IV-D)"] and summary == []


@pytest.mark.parametrize(
    "accs, held, want",
    [
        ({"1e-05": 0.50, "0.0001": 0.80}, 600, True),  # 30 points apart, half-widths about 3.5
        ({"1e-05": 0.75, "0.0001": 0.758, "0.001": 0.75}, 600, False),  # the paper budget's spread
        ({"1e-05": 0.80, "0.0001": 0.80}, 600, False),  # a tie
        ({"1e-05": 0.50, "0.0001": 0.60}, 20, False),  # 10 points, but on 20 samples
    ],
)
def test_an_l2_pick_is_resolved_only_beyond_both_intervals(accs, held, want):
    metrics = {"knowledge_l2": 1e-4, "l2search_heldout": held, **{f"l2search_acc_{k}": v for k, v in accs.items()}}
    assert nshot.l2_pick_resolved(metrics) is want


def test_no_search_record_no_judgement(tmp_path):
    assert nshot.l2_pick_resolved({"knowledge_l2": 1e-4}) is None  # a fixed l2, or an older record
    runs = [
        _run(
            "transfer",
            metrics={
                "knowledge_l2": 1e-4,
                "l2search_heldout": 600,
                "l2search_acc_1e-05": 0.5,
                "l2search_acc_0.0001": 0.8,
            },
        ),
        _run(
            "transfer",
            metrics={
                "knowledge_l2": 1e-4,
                "l2search_heldout": 600,
                "l2search_acc_1e-05": 0.75,
                "l2search_acc_0.0001": 0.76,
            },
        ),
        _run("transfer", metrics={"knowledge_l2": 3e-3}),
    ]
    text = " ".join(nshot._strength(_rec(runs), _strength_rows(), tmp_path / "s.png").text)
    assert "on 1 of 2 split(s); elsewhere it is not resolved" in text
    text = " ".join(nshot._strength(_rec(runs[2:]), _strength_rows(), tmp_path / "s.png").text)
    assert "beat every other value" not in text


def test_the_summary_gives_one_task_no_interval():
    assert nshot.ci_cell(0.0234) == "±2.3"
    assert nshot.ci_cell(math.nan) == "— (1 split)"  # --splits 1: was printed as ±nan


def test_table_one_intervals_are_over_the_split_means():
    splits = _splits(_flat, ["OL-mean", "NK"], [1], runs=4, n_splits=3)
    r = _cells(splits)[("OL-mean", 1)]
    means = [0.70 + 0.01 + 0.1 * (i - 1) for i in range(3)]  # each split's mean over its 4 runs
    assert (r["splits"], r["tasks"]) == (3, 12)
    assert r["mean"] == pytest.approx(np.mean(means)) and r["std"] == pytest.approx(np.std(means, ddof=1))
    assert r["ci95"] == pytest.approx(stats.t.ppf(0.975, 2) * np.std(means, ddof=1) / math.sqrt(3))
    # the old interval over tasks, 1.96 std / sqrt(12), is several times narrower here
    accs = [a for _, rows in splits.values() for k, m, n, _, _, a in rows if m == "OL-mean"]
    assert r["ci95"] > 3 * 1.96 * np.std(accs, ddof=1) / math.sqrt(12)


def test_method_comparisons_are_paired_per_split_with_holm():
    # OL-mean beats NN by about 4 points on every split, while the splits themselves move by 10:
    # only the pairs resolve it.  OL-mean against OL swings from -2 to +4 points: not resolved.
    wiggle = {"OL": [0.03, -0.03, 0.02, -0.02], "NN": [0.002, -0.002, 0.001, -0.001], "OL-mean": [0.0] * 4}

    def acc(m, n, i):
        return {"OL-mean": 0.70, "OL": 0.69, "NN": 0.66}[m] + 0.1 * i + wiggle[m][i]

    splits = _splits(acc, ["OL-mean", "OL", "NN"], [1, 5], n_splits=4, spread=0.0)
    found = nshot.method_comparisons(splits, ["NN", "OL", "OL-mean"], [1, 5])
    assert [(c.shots, c.a, c.b) for c in found] == [(n, "OL-mean", m) for n in (1, 5) for m in ("NN", "OL")]
    nn = found[0]
    a = [np.mean([x for k, m, s, _, _, x in rows if m == "OL-mean" and s == 1]) for _, rows in splits.values()]
    b = [np.mean([x for k, m, s, _, _, x in rows if m == "NN" and s == 1]) for _, rows in splits.values()]
    assert nn.test.paired and nn.test.p == pytest.approx(stats.ttest_rel(a, b).pvalue)
    assert stats.ttest_ind(a, b, equal_var=False).pvalue > 0.05  # unpaired, the splits' spread hides it
    assert nn.outcome == "supported" and nn.family == 4
    assert [c.p_holm for c in found] == pytest.approx(list(holm_adjusted([c.test.p for c in found])))
    ol = found[1]
    assert ol.outcome == "not resolved" and ol.needed is not None
    section = nshot._comparisons_section(found)
    assert section.tables[0].rows[0][4] == "supported"
    # without OL-mean: the first method is the reference, two-sided
    other = nshot.method_comparisons(splits, ["NN", "OL"], [1])
    assert [(c.a, c.b, c.directed) for c in other] == [("NN", "OL", False)]
