"""A report's document: rendering every part escaped, its CSV, and the banner and status line it opens with."""

from types import SimpleNamespace

from tactile_tune.reports.document import Report, Section, Table, banner, status_line, table_csv, to_html, to_markdown
from tactile_tune.reports.record import SweepRecord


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
    return SimpleNamespace(
        info=SimpleNamespace(status=status, run_id=run_id, run_name=run_name),
        data=SimpleNamespace(tags={f"tactile_tune.{k}": v for k, v in tags.items()}),
    )


def _record(state: str, trials: int, runs: list) -> SweepRecord:
    parent = _run("FINISHED", {"sweep": "s1", "data": "synthetic", "trials": str(trials), "state": state}, "p1")
    return SweepRecord("sqlite:///x.db", None, "0", "glove_grid", parent, runs)


def test_a_report_opens_with_what_is_missing_and_why():
    runs = [_run("FINISHED", {"outcome": "completed"}), _run("FINISHED", {"outcome": "diverged"}), _run("FAILED", {})]
    rec = _record("interrupted", 4, runs)
    assert rec.finished == runs[:1]  # a diverged run has no result to count
    lines = banner(rec, "Each cell: x.")
    assert lines[0].startswith("Data: SYNTHETIC") and lines[2] == "Each cell: x. Sweep s1, MLflow parent run p1."
    assert (
        lines[1]
        == status_line(rec)
        == (
            "INCOMPLETE: sweep s1 was interrupted; 2 of 4 trials are missing from these tables "
            "(0 running or interrupted, 1 failed, 1 not started)."
        )
    )
    done = _record("finished", 1, runs[:1])
    assert status_line(done) is None and len(banner(done, "x")) == 2
