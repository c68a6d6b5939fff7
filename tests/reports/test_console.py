"""``tactile-tune report`` prints the findings table: on a recorded store (tests/recorded_store.py),
no Ray and no training."""

from click.testing import CliRunner

from tactile_tune.cli import main
from tactile_tune.reports.console import columns, print_summary
from tactile_tune.reports.findings import COLUMNS
from tests.recorded_store import glove_store


def test_the_summary_prints_one_row_per_finding(capsys):
    print_summary("glove_grid", "t", [("nframes", "N=2 vs N=1", "50.0 ±1.0 vs 40.0 ±1.0", "supported: +10.0")])
    out = capsys.readouterr().out
    assert "N=2 vs N=1" in out and "supported: +10.0" in out and "verdict" in out
    print_summary("nshot", "t", [])
    assert capsys.readouterr().out == ""
    assert columns("glove_grid") == COLUMNS and columns("nshot")[0] == "method"


def test_report_prints_the_findings(tmp_path, monkeypatch):
    store = glove_store(tmp_path / "store", {"nf": ("nframes", ["1", "2"])}, repeats=3)
    monkeypatch.setenv("COLUMNS", "200")  # one line per row
    args = ["report", "glove_grid", "--sweep", "nf", "--format", "csv", "--no-log"]
    r = CliRunner().invoke(main, [*args, "--out", str(tmp_path / "out"), "--tracking-uri", store.uri])
    assert r.exit_code == 0, r.output
    lines = r.output.splitlines()
    row = next(ln for ln in lines if "N=2 vs N=1" in ln)
    assert "paired, p_Holm" in row and any(v in row for v in ("supported", "contradicted", "not resolved"))
    assert any("N=2: cluster − random, paired" in ln for ln in lines)
    with open(tmp_path / "out" / "tables" / "findings.csv") as f:
        assert "p_holm" in f.readline()
