"""How much does one setting move a glove sweep's results?  Paired by seed, per group.

Question: does training in bf16 (or with the mean fusion head) move a glove sweep's results,
paired by seed, by more than the paired interval holds?

Answer (2026-12-25, 2-core AMD EPYC, avx512_bf16, no AMX): bf16 - fp32 test top-1 over 3 epochs
and 5 seeds is +0.06, -0.40 and -0.02 points at N = 1, 3 and 7, none resolved; at N = 3 over 8
epochs, batch 64, -1.58 [-3.50, +0.34], not resolved after Holm's correction.  So ``auto`` stays
bf16 on this CPU up to 8 epochs (``GLOVE_BF16_MAX_EPOCHS``, trainables/glove.py).  The mean head
against conv at N = 7 resolved nothing; the default stays conv (docs/benchmarks.md,
docs/protocol_glove.md).

A space file whose grid crosses the setting with what it is grouped by, e.g. for the training
precision at 1, 3 and 7 frames::

    grid: {n_frames: [1, 3, 7], precision: [fp32, bf16]}

run with ``tactile-tune run FILE``; then, in the folder with its ``mlflow.db``::

    python studies/paired_shift.py --axis precision --a fp32 --b bf16 --by n_frames [--sweep NAME]

For each value of ``--by``: test top-1 and cluster top-1 of ``b`` minus ``a``, paired by the
trial's seed (the same seed gives both the same initial weights and sample order), as the
mean and its Student t 95% interval in points, with the seed-to-seed sd of each arm; and each
arm's median trial wall time (a trial's run, from its MLflow start to its end: comparable only
within one sweep on one machine).  Reads the store only.
"""

from __future__ import annotations

import argparse
import statistics
from collections import defaultdict

import mlflow
import numpy as np

from tactile_tune.reports.stats import summarize

METRICS = ("test_top1", "test_cluster_top1")


def interval(d: list[float]) -> str:
    s = summarize(100 * np.asarray(d))
    if s["n"] < 2:
        return f"{s['mean']:+.2f} (one pair)"
    return f"{s['mean']:+.2f} [{s['mean'] - s['ci95']:+.2f}, {s['mean'] + s['ci95']:+.2f}]"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--store", default="sqlite:///mlflow.db")
    ap.add_argument("--axis", required=True)
    ap.add_argument("--a", required=True)
    ap.add_argument("--b", required=True)
    ap.add_argument("--by", required=True)
    ap.add_argument("--sweep", help="the sweep's name (tag tactile_tune.sweep); default: every finished trial")
    args = ap.parse_args()
    client = mlflow.MlflowClient(args.store)
    exps = [e.experiment_id for e in client.search_experiments()]
    where = "tags.`tactile_tune.role` = 'trial' and attributes.status = 'FINISHED'"
    if args.sweep:
        where += f" and tags.`tactile_tune.sweep` = '{args.sweep}'"
    cells: dict[tuple[str, str], dict[str, dict]] = defaultdict(dict)
    for r in client.search_runs(exps, where, max_results=50_000):
        p = r.data.params
        if args.axis not in p or args.by not in p:
            continue
        row = {m: r.data.metrics.get(m) for m in METRICS}
        row["s"] = (r.info.end_time - r.info.start_time) / 1000
        cells[(p[args.by], p[args.axis])][p["seed"]] = row
    groups = sorted({g for g, _ in cells}, key=lambda v: (len(v), v))
    print(f"{args.axis}: {args.b} - {args.a}, paired by seed, points (mean [Student t 95% CI]); by {args.by}")
    print(
        f"| {args.by} | seeds | test top-1 {args.a} / {args.b} (sd) | {args.b} - {args.a} | "
        f"cluster top-1 {args.b} - {args.a} | median s {args.a} / {args.b} |"
    )
    print("|---|---|---|---|---|---|")
    for g in groups:
        a, b = cells.get((g, args.a), {}), cells.get((g, args.b), {})
        seeds = sorted(a.keys() & b.keys(), key=int)
        if not seeds:
            continue
        cols = []
        for m in METRICS:
            d = [b[s][m] - a[s][m] for s in seeds if a[s][m] is not None and b[s][m] is not None]
            cols.append(interval(d) if d else "—")
        ta, tb = [100 * a[s]["test_top1"] for s in seeds], [100 * b[s]["test_top1"] for s in seeds]
        sd = f"{np.mean(ta):.1f} ({np.std(ta, ddof=1):.1f}) / {np.mean(tb):.1f} ({np.std(tb, ddof=1):.1f})"
        secs = f"{statistics.median(a[s]['s'] for s in seeds):.0f} / {statistics.median(b[s]['s'] for s in seeds):.0f}"
        print(f"| {g} | {len(seeds)} | {sd} | {cols[0]} | {cols[1]} | {secs} |")


if __name__ == "__main__":
    main()
