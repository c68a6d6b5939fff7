"""The benchmarks as data: the targets' checks and the measurements written as JSON, the
document's tables generated from the results files, and the tables in docs/benchmarks.md the
ones the files give."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _module(name: str):
    spec = importlib.util.spec_from_file_location(f"bench_{name}", ROOT / "bench" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


tables = _module("tables")


def test_the_checks_are_written_as_json_and_a_miss_exits_1(tmp_path):
    script = (
        "from targets import check, measure, verdict\n"
        "check('ratio', 0.97, '>=', 0.95)\n"
        "check('lag s', 7.0, '<', 5.0)\n"
        "measure('speed-up', 1.5, 'x')\n"
        "verdict()\n"
    )
    out = tmp_path / "checks.json"
    env = {"BENCH_TARGETS_JSON": str(out), "PYTHONPATH": str(ROOT / "bench")}
    proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True)
    assert proc.returncode == 1 and "1 target(s) not met: lag s" in proc.stdout
    assert json.loads(out.read_text()) == {
        "checks": [
            {"target": "ratio", "op": ">=", "limit": 0.95, "value": 0.97, "met": True},
            {"target": "lag s", "op": "<", "limit": 5.0, "value": 7.0, "met": False},
        ],
        "measures": [{"what": "speed-up", "value": 1.5, "unit": "x"}],
    }


def _run(started: str, cpu: str, scripts: dict) -> dict:
    machine = {"cpu": cpu, "flags": ["avx2"], "cores": 2}
    return {"started": started, "machine": machine, "versions": {}, "scripts": scripts}


def test_each_target_shows_its_latest_measurement():
    old = _run("2026-12-01T10:00:00+00:00", "old CPU", {"a": {"rc": 0, "checks": [_check("x", 0.5, True)]}})
    new = _run("2026-12-02T10:00:00+00:00", "new CPU", {"a": {"rc": 1, "checks": [_check("x", 0.9, False)]}})
    table = tables.render([old, new])
    row = next(line for line in table.splitlines() if "`a`" in line)
    assert "0.900" in row and "NOT met" in row and "new CPU" in row and "2026-12-02T10:00" in row
    assert "old CPU" not in table


def test_a_script_that_wrote_no_check_is_a_row_saying_so():
    broken = _run("2026-12-03T10:00:00+00:00", "cpu", {"b": {"rc": 2, "checks": [], "tail": ["boom"]}})
    assert "no check written (exit 2)" in tables.render([broken])


def _check(what: str, value: float, met: bool) -> dict:
    return {"target": what, "op": ">=", "limit": 0.8, "value": value, "met": met}


def test_measurements_show_their_latest_value_in_their_own_table():
    def measured(started, value):
        res = {"kind": "measures", "rc": 0, "checks": [], "measures": [{"what": "w", "value": value, "unit": "min"}]}
        return _run(started, "cpu", {"projection": res})

    runs = [measured("2026-12-01T10:00:00+00:00", 30.5), measured("2026-12-02T10:00:00+00:00", 58.25)]
    table = tables.render_measures(runs)
    assert "| `projection` | w | 58.25 min | 2026-12-02T10:00 |" in table and "30.5" not in table
    assert "projection" not in tables.render(runs)  # no target: not a row of the targets' table
    broken = _run("2026-12-03T10:00:00+00:00", "cpu", {"memory": {"kind": "measures", "rc": 1, "measures": []}})
    assert "nothing written (exit 1)" in tables.render_measures([broken])
    why = {"kind": "measures", "rc": 0, "measures": [], "tail": ["bf16 is emulated on this CPU"]}
    skipped = _run("2026-12-03T10:00:00+00:00", "cpu", {"precision": why})
    assert "| not measured: bf16 is emulated on this CPU |" in tables.render_measures([skipped])
    big = _run(
        "2026-12-03T10:00:00+00:00",
        "cpu",
        {"p": {"kind": "measures", "rc": 0, "measures": [{"what": "paper", "value": 269_212.4, "unit": "min"}]}},
    )
    assert "| 269,212 min |" in tables.render_measures([big])


def test_the_document_holds_the_tables_the_results_give():
    doc = (ROOT / "docs" / "benchmarks.md").read_text()
    assert tables.render_doc(doc, tables.load()) == doc, "run python bench/tables.py --write"
