"""Pure parts of reports and searches: rendering, compare's verdict, distributions, trial identity."""

import math
from types import SimpleNamespace

import pytest

from tactile_tune.errors import InputError
from tactile_tune.reports.compare import verdict
from tactile_tune.reports.document import Report, Section, Table, banner, status_line, table_csv, to_html, to_markdown
from tactile_tune.reports.glove_tables import value_order
from tactile_tune.reports.record import SweepRecord
from tactile_tune.search_spaces.search import Dist
from tactile_tune.trials import complete_spec


def _report():
    t = Table("t", ["a", "b"], [["1 | 2", "<x>"]], caption="cap")
    return Report("Title", ["SYNTHETIC data", "second"], [Section("S", ["para"], [t], [("p.png", "plot")])])


def test_markdown_and_html_render_every_part_escaped():
    md, html = to_markdown(_report()), to_html(_report())
    assert md.startswith("# Title") and "> **SYNTHETIC data**" in md and "| 1 \\| 2 | <x> |" in md
    assert "![plot](images/p.png)" in md and "Contents: S" in md
    assert "&lt;x&gt;" in html and "<x>" not in html and "src='images/p.png'" in html
    assert "<a href='#s0'>S</a>" in html


def test_csv_prefers_numeric_rows():
    t = Table("t", ["a"], [["80.1 ± 1.0"]], data=[{"mean": 0.801, "ci95": 0.01}])
    assert table_csv(t).splitlines() == ["mean,ci95", "0.801,0.01"]
    assert table_csv(Table("u", ["a"], [["x"]])).splitlines() == ["a", "x"]


def _run(status: str, tags: dict, run_id: str = "r", run_name: str = "r"):
    return SimpleNamespace(info=SimpleNamespace(status=status, run_id=run_id, run_name=run_name),
                           data=SimpleNamespace(tags={f"tactile_tune.{k}": v for k, v in tags.items()}))


def _record(state: str, trials: int, runs: list) -> SweepRecord:
    parent = _run("FINISHED", {"sweep": "s1", "data": "synthetic", "trials": str(trials), "state": state}, "p1")
    return SweepRecord("sqlite:///x.db", None, "0", "glove_grid", parent, runs)


def test_a_report_opens_with_what_is_missing_and_why():
    runs = [_run("FINISHED", {"outcome": "completed"}), _run("FINISHED", {"outcome": "diverged"}),
            _run("FAILED", {})]
    rec = _record("interrupted", 4, runs)
    assert rec.finished == runs[:1]  # a diverged run has no result to count
    lines = banner(rec, "Each cell: x.")
    assert lines[0].startswith("Data: SYNTHETIC") and lines[2] == "Each cell: x. Sweep s1, MLflow parent run p1."
    assert lines[1] == status_line(rec) == (
        "INCOMPLETE: sweep s1 was interrupted; 2 of 4 trials are missing from these tables "
        "(0 running or interrupted, 1 failed, 1 not started).")
    done = _record("finished", 1, runs[:1])
    assert status_line(done) is None and len(banner(done, "x")) == 2


def test_values_sort_as_numbers_then_as_words():
    values = ["resnet18", "0.1", "1e-3", "10", None, "after"]
    assert sorted(values, key=value_order) == ["1e-3", "0.1", "10", None, "after", "resnet18"]


@pytest.mark.parametrize("a, b, want", [
    ((0.5, 0.1), (0.65, 0.1), "no (~3 repeats)"), ((0.5, 0.1), (0.75, 0.1), "yes"),
    ((0.5, math.nan), (0.5, 0.1), "n/a"), ((0.5, 0.1), (0.5, 0.1), "no")])
def test_compare_verdict(a, b, want):
    def s(m, ci):  # two repeats with std 0.02: t(0.975, 1) * 0.02 / sqrt(2) = 0.18, given as ci
        return {"n": 2, "mean": m, "std": 0.02, "ci95": ci}

    assert verdict(s(*a), s(*b)) == want


@pytest.mark.parametrize("kind, args, message", [
    ("loguniform", (0, 1), "need 0 < low < high"), ("uniform", (2, 1), "need low < high"),
    ("choice", (), "at least one value"), ("normal", (0, 1), "unknown distribution"),
    ("uniform", ("a", 1), "must be numbers")])
def test_bad_distributions_are_refused(kind, args, message):
    with pytest.raises(InputError, match=message):
        Dist(kind, args)


def test_randint_is_inclusive_as_written():
    d = Dist("randint", (1, 3)).to_tune()
    assert (d.lower, d.upper) == (1, 4)


def test_a_searched_trial_gets_a_stable_identity_from_its_ray_id():
    spec = {"space": "glove_grid", "arch": "resnet10_v1", "searched": ["lr"], "lr": 0.000123456}
    a, b = complete_spec(spec, "abc123"), complete_spec(spec, "abc123")
    assert a == b and a["key"] == "glove_grid/search/abc123" and a["value"] == "lr=0.000123"
    assert complete_spec(spec, "abc124")["seed"] != a["seed"]
    grid = {"key": "k", "seed": 3}
    assert complete_spec(grid, "zzz") is grid  # a grid trial keeps its own key and seed
