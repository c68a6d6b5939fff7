"""Every script in bench/ still imports: a renamed or removed function of the package breaks
the benchmark that uses it here, not the next time someone runs it."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench"
SCRIPTS = sorted(BENCH.glob("*.py"))


def test_the_scripts_are_found():
    assert len(SCRIPTS) > 10 and (BENCH / "precision.py") in SCRIPTS


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_a_bench_script_imports(script, monkeypatch):
    monkeypatch.syspath_prepend(str(BENCH))  # the scripts import their siblings, as when run there
    spec = importlib.util.spec_from_file_location(f"bench_{script.stem}", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # the module's top level only: each runs under __main__
    assert module.__doc__, f"{script.name} says what it measures in its docstring"
