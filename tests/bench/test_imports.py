"""Every script in bench/ and studies/ still imports: a renamed or removed function of the
package breaks the benchmark or study that uses it here, not the next time someone runs it."""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BENCH, STUDIES = ROOT / "bench", ROOT / "studies"
SCRIPTS = sorted(BENCH.glob("*.py")) + sorted(STUDIES.glob("*.py"))


def test_the_scripts_are_found():
    assert (BENCH / "precision.py") in SCRIPTS and (STUDIES / "val_split.py") in SCRIPTS


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_a_script_imports(script, monkeypatch):
    monkeypatch.syspath_prepend(str(script.parent))  # the scripts import their siblings, as when run there
    spec = importlib.util.spec_from_file_location(f"{script.parent.name}_{script.stem}", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # the module's top level only: each runs under __main__
    assert module.__doc__, f"{script.name} says what it measures in its docstring"


@pytest.mark.parametrize("script", sorted(STUDIES.glob("*.py")), ids=lambda p: p.name)
def test_a_study_states_its_question_and_its_answer(script):
    # A study is an investigation run once: its docstring keeps what it asked and what it found,
    # so the answer is read where the code is, not only in a doc that may move on.
    doc = ast.get_docstring(ast.parse(script.read_text())) or ""
    assert "\nQuestion:" in f"\n{doc}" and "\nAnswer" in f"\n{doc}", (
        f"{script.name}: no Question:/Answer in its docstring"
    )


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_a_script_uses_the_package_by_its_public_names(script):
    # A private name (``_fit``, ``_train_epoch``) may change without notice; a benchmark that
    # times the package's own parts asks for them by the names the package keeps.
    tree = ast.parse(script.read_text())
    modules = set()  # local names bound to tactile_tune modules
    private = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("tactile_tune"):
            private += [a.name for a in node.names if a.name.startswith("_")]
            modules |= {a.asname or a.name for a in node.names}
        elif isinstance(node, ast.Import):
            modules |= {a.asname or a.name for a in node.names if a.name.startswith("tactile_tune")}
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in modules:
            if node.attr.startswith("_") and not node.attr.startswith("__"):
                private.append(f"{node.value.id}.{node.attr}")
    assert not private, f"{script.name} uses private names of the package: {private}"
