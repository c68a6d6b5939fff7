"""The benchmarks as data: the targets' checks written as JSON, the document's table generated
from the results files, and the table in docs/benchmarks.md the one the files give."""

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
        "from targets import check, verdict\n"
        "check('ratio', 0.97, '>=', 0.95)\n"
        "check('lag s', 7.0, '<', 5.0)\n"
        "verdict()\n"
    )
    out = tmp_path / "checks.json"
    env = {"BENCH_TARGETS_JSON": str(out), "PYTHONPATH": str(ROOT / "bench")}
    proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True)
    assert proc.returncode == 1 and "1 target(s) not met: lag s" in proc.stdout
    assert json.loads(out.read_text()) == [
        {"target": "ratio", "op": ">=", "limit": 0.95, "value": 0.97, "met": True},
        {"target": "lag s", "op": "<", "limit": 5.0, "value": 7.0, "met": False},
    ]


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


def test_the_document_holds_the_table_the_results_give():
    doc = (ROOT / "docs" / "benchmarks.md").read_text()
    assert tables.replace_block(doc, tables.render(tables.load())) == doc, "run python bench/tables.py --write"
