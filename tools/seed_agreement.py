"""Do two runs of one glove grid with different seeds agree on the verdicts?

    python tools/seed_agreement.py /path/run_seed0 /path/run_seed100 [--sweep-a NAME] [--sweep-b NAME]

Each folder holds an ``mlflow.db`` (``tactile-tune run glove_grid`` was run there, the second
with ``--set seed=100``).  Printed, in Markdown: each run's findings table as the report gives it,
how often the two runs' verdicts agree (the headline claims: more frames help, the lr optimum,
cluster over random at N = 2; then every row), and how much pairing by seed narrows each
comparison (the sd of the paired differences against the unpaired root mean variance).
Reads the stores only.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from tactile_tune.reports.findings import Finding, claims, finals_of, glove_findings
from tactile_tune.reports.glove import racing_of
from tactile_tune.reports.glove_tables import collect
from tactile_tune.reports.record import open_sweep
from tactile_tune.reports.stats import compare_unpaired

HEADLINE = ("nframes", "lr")  # every row of these two studies, and cluster at N = 2
HEADLINE_ROWS = {("cluster", "N=2: cluster − random, paired")}


def findings_of(folder: Path, sweep: str | None) -> tuple[str, list[Finding], dict]:
    """The sweep's name, its findings and its (study, value, epoch) groups."""
    with open_sweep(f"sqlite:///{folder / 'mlflow.db'}", sweep, "glove_grid") as rec:
        groups = collect(rec.client, rec.finished)
        # A raced sweep (--repeats auto) is judged by its sequential rule, as its report is.
        return rec.name, glove_findings(groups, rec.synthetic, racing=racing_of(rec)), groups


def is_headline(f: Finding) -> bool:
    return f.study in HEADLINE or (f.study, f.comparison) in HEADLINE_ROWS


def agreement(a: list[Finding], b: list[Finding]) -> list[tuple[str, str, str, str, bool]]:
    """(study, comparison, outcome in a, outcome in b, the same) for the rows both runs have."""
    by_b = {(f.study, f.comparison): f for f in b}
    return [
        (f.study, f.comparison, f.outcome, by_b[k].outcome, f.outcome == by_b[k].outcome)
        for f in a
        if (k := (f.study, f.comparison)) in by_b
    ]


def markdown(rows: list[tuple], header: tuple[str, ...]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def pairing_gain(findings: list[Finding], groups: dict) -> list[tuple[str, str, str, str]]:
    """Per paired comparison of two configurations: the sd of the per-seed differences against the
    sd a difference of two independent cells would have (sqrt(var a + var b)), in points."""
    finals = finals_of(groups)
    plan = {(c.study, c.comparison): c for fam in claims(finals, {}).values() for c in fam}
    out = []
    for f in findings:
        c = plan.get((f.study, f.comparison))
        if c is None or f.study == "cluster" or not f.test.paired:
            continue
        w = compare_unpaired(finals[c.study][c.a]["test_top1"], finals[c.study][c.b]["test_top1"])
        independent = math.sqrt(2) * w.sd  # w.sd is the root mean variance of the two cells
        ratio = f.test.sd / independent if independent and math.isfinite(independent) else math.nan
        out.append((f.study, f.comparison, f"{100 * f.test.sd:.1f}", f"{100 * independent:.1f}", f"{ratio:.2f}"))
    return out


def main(argv: list[str] | None = None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--sweep-a")
    ap.add_argument("--sweep-b")
    args = ap.parse_args(argv)
    name_a, fa, ga = findings_of(args.a, args.sweep_a)
    name_b, fb, gb = findings_of(args.b, args.sweep_b)
    cols = ("study", "comparison", "test top-1 % (±95% CI)", "verdict")
    parts = []
    for folder, name, f in ((args.a, name_a, fa), (args.b, name_b, fb)):
        parts += [f"### {folder} (sweep {name})", "", markdown([x.row() for x in f], cols), ""]
    agree = agreement(fa, fb)
    head = [r for r in agree if is_headline(next(f for f in fa if (f.study, f.comparison) == r[:2]))]
    parts += [
        "### Agreement",
        "",
        f"Headline verdicts (more frames help, the lr optimum, cluster at N = 2): "
        f"{sum(r[4] for r in head)} of {len(head)} agree; every row: {sum(r[4] for r in agree)} of {len(agree)}.",
        "",
        markdown([(*r[:4], "yes" if r[4] else "no") for r in agree], ("study", "comparison", name_a, name_b, "agree")),
        "",
        "### What pairing by seed removes (points of test top-1)",
        "",
    ]
    for name, f, g in ((name_a, fa, ga), (name_b, fb, gb)):
        rows = pairing_gain(f, g)
        parts += [f"{name}:", "", markdown(rows, ("study", "comparison", "paired sd", "independent sd", "ratio")), ""]
    text = "\n".join(parts)
    print(text)
    return text


if __name__ == "__main__":
    main()
