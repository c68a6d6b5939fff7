"""Does validation predict test?  The val-test gap of each way to hold out validation.

Question: does a choice made on validation read off test the same way whichever way validation is
held out?

Answer (2026-12-24, 2-core AMD EPYC, avx512_bf16, no AMX): with the tail of each training
recording as validation, val - test is +27.2, +19.8 and +26.2 points on seeds 0, 1, 2; with a
held-out recording +5.0, -4.6 and 0.0, but test top-1 falls about 8 points.  The default split
stays the tail, ``by_recording`` (docs/protocol_glove.md, docs/data_glove.md).

A logistic regression (C = 0.05, the active cells flattened) is trained on the balanced TRAIN
frames of a glove file and scored on its balanced VAL and TEST frames, under ``by_recording``
(validation: the tail of each training recording) and ``holdout_recording`` (validation: one
whole training recording per object).  The gap between val and test is how far a choice made
on validation reads off test; test accuracy is what holding a recording out costs training.

    python studies/val_split.py [--data path/to/file.mat] [--seeds 0,1,2]

Without ``--data`` it reads (or generates) the quick synthetic file of each seed in the CLI's
cache, ``.tactile_tune/data`` of the folder it runs in (``--cache`` for another).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from sklearn.linear_model import LogisticRegression

from tactile_tune.data import glove_synth
from tactile_tune.data.stag import TEST, TRAIN, VAL, GloveDataset, load_stag, partition


def scores(ds: GloveDataset) -> dict[str, tuple[float, float, int]]:
    x = ds.x[:, ds.mask]
    out = {}
    for kind in ("by_recording", "holdout_recording"):
        part = partition(ds, kind)
        pick = {k: ds.balanced & (part == k) for k in (TRAIN, VAL, TEST)}
        clf = LogisticRegression(C=0.05, max_iter=2000).fit(x[pick[TRAIN]], ds.y[pick[TRAIN]])
        val, test = (float(clf.score(x[pick[k]], ds.y[pick[k]])) for k in (VAL, TEST))
        out[kind] = (val, test, int(pick[TRAIN].sum()))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path)
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--cache", type=Path, default=Path(".tactile_tune/data"))
    args = ap.parse_args()
    if args.data:
        named = [(args.data.name, load_stag(args.data))]
    else:
        seeds = [int(s) for s in args.seeds.split(",")]
        named = [(f"synthetic quick, seed {s}", glove_synth.synthetic_dataset(args.cache, "quick", s)) for s in seeds]
    print("| file | split | train frames | val top-1 | test top-1 | val - test |")
    print("|---|---|---|---|---|---|")
    for name, ds in named:
        t0 = time.perf_counter()
        for kind, (val, test, n) in scores(ds).items():
            print(f"| {name} | {kind} | {n} | {100 * val:.1f}% | {100 * test:.1f}% | {100 * (val - test):+.1f} |")
        print(f"<!-- {name}: {time.perf_counter() - t0:.0f} s -->")


if __name__ == "__main__":
    main()
