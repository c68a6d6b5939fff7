"""tools/seed_agreement.py on two recorded stores (tests/recorded_store.py): both findings tables,
the agreement of the verdicts, and what pairing removes."""

import importlib.util
from pathlib import Path

from tests.recorded_store import glove_store

SCRIPT = Path(__file__).parents[2] / "tools" / "seed_agreement.py"


def _tool():
    spec = importlib.util.spec_from_file_location("seed_agreement", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_two_runs_side_by_side(tmp_path, capsys):
    for run in ("s0", "s100"):
        glove_store(tmp_path / run, {run: ("nframes", ["1", "2"])}, repeats=3)
    tool = _tool()
    text = tool.main([str(tmp_path / "s0"), str(tmp_path / "s100")])
    assert text.strip() == capsys.readouterr().out.strip()
    assert f"### {tmp_path / 's0'} (sweep s0)" in text and f"### {tmp_path / 's100'} (sweep s100)" in text
    _, fa, _ = tool.findings_of(tmp_path / "s0", None)
    _, fb, _ = tool.findings_of(tmp_path / "s100", None)
    agree = tool.agreement(fa, fb)
    assert [r[:2] for r in agree] == [("nframes", "N=2 vs N=1"), ("cluster", "N=2: cluster − random, paired")]
    same = sum(r[4] for r in agree)
    assert f"Headline verdicts (more frames help, the lr optimum, cluster at N = 2): {same} of 2 agree" in text
    assert all(r[2] == a.outcome and r[3] == b.outcome for r, a, b in zip(agree, fa, fb))
    assert "| nframes | N=2 vs N=1 |" in text.split("What pairing by seed removes")[1]
