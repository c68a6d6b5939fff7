"""Epochs trained by the paper-profile glove grid, read off learning curves and with
configurations shared between studies run once, against the naive plan that runs every
epoch value of the epochs and architecture studies, and every study's trials, separately.

The LR schedule depends only on the epoch index and every epoch's draws are seeded by
(seed, epoch), so one run of E epochs read at e <= E gives the numbers of a separate
e-epoch run (tests/trainables check the schedule). Pure arithmetic on the real plan:

    python bench/epochs_amortisation.py
"""

from __future__ import annotations

from collections import defaultdict

from targets import check, verdict

from tactile_tune.search_spaces.glove_grid import STUDIES, plan


def main() -> None:
    p = plan("all", "paper", {})
    ours, naive = defaultdict(int), defaultdict(int)
    for t in p.trials:
        e = t.config["epochs"]
        ours[t.study] += e
        # Naive: a separate run per epoch value read (the curve), else the run itself.
        naive[t.study] += sum(t.read_at) if len(t.read_at) > 1 else e
        for alias in t.config.get("aliases", []):  # shared with another study: naive runs it again
            naive[alias.split(":")[0]] += e
    print("| study | epochs trained | naive plan | ratio |")
    print("|---|---|---|---|")
    for s in STUDIES:
        print(f"| {s} | {ours[s]} | {naive[s]} | {ours[s] / naive[s]:.3f} |")
    curve = [s for s in STUDIES if STUDIES[s].curve]
    o, n = sum(ours[s] for s in curve), sum(naive[s] for s in curve)
    print(f"| curve studies ({', '.join(curve)}) | {o} | {n} | **{o / n:.3f}** |")
    o, n = sum(ours.values()), sum(naive.values())
    print(f"| whole paper grid | {o} | {n} | **{o / n:.3f}** |")
    check("paper grid epochs / naive plan", o / n, "<=", 0.6)
    verdict()


if __name__ == "__main__":
    main()
