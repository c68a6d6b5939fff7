"""What STAG's K-means step costs: n_init 50 against 4, on a profile's val and test partitions.

Question: how much more do STAG's 50 K-means initialisations cost than the 4 used before?

Answer (2026-12-15, one BLAS thread, median of 2): fitting the quick set's 81 val and test
recordings for N = 2 and 3 takes 2.46 s with n_init 50 against 0.45 s with n_init 4 (5.4x).  The
fits are cached per data set, split and N, so a sweep pays this once; the cluster selection keeps
STAG's 50 (``KMEANS_INITS``, frames.py; docs/benchmarks.md).

Fits the cluster selection (PCA(8) per recording, one global min-max scale,
KMeans(k = N)) for every N of the profile, once with the STAG code's 50
initialisations and once with 4 (this project's setting before 2026-12-15), in
one process, alternating, and prints the seconds of each and their ratio.  The
fits are per recording and cached, so a sweep pays this once per data set.

    python studies/kmeans_cost.py [--profile quick] [--rounds 2]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from tactile_tune import frames
from tactile_tune.data.glove_synth import synthetic_dataset
from tactile_tune.data.stag import partition
from tactile_tune.frames import ClusterSelection, FramePools
from tactile_tune.glove_bundle import EVAL_PARTS
from tactile_tune.search_spaces.glove_profiles import PROFILES


def fit_all(ds, pools: dict, n_values: list[int], inits: int) -> float:
    frames.KMEANS_INITS = inits  # read at fit time
    t = time.perf_counter()
    for p in pools.values():
        ClusterSelection.fit(ds.x, ds.recording, p, n_values, seed=0, mask=ds.mask)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--cache", default=".tactile_tune")
    a = ap.parse_args()
    prof = PROFILES[a.profile]
    ds = synthetic_dataset(Path(a.cache) / "data", profile=prof.synth_size)
    part = partition(ds, "by_recording", seed=0)
    pools = {
        name: FramePools.build(ds.recording, ds.valid, ds.balanced, part, which) for name, which in EVAL_PARTS.items()
    }
    n_values = [n for n in range(2, prof.max_frames + 1)]
    times: dict[int, list[float]] = {50: [], 4: []}
    for _ in range(a.rounds):
        for inits in times:
            times[inits].append(fit_all(ds, pools, n_values, inits))
    t50, t4 = (float(np.median(times[k])) for k in (50, 4))
    recordings = sum(len(np.unique(p.start)) for p in pools.values())
    print(
        f"{a.profile}: {recordings} recordings x N in {n_values}: n_init 50 {t50:.2f} s, n_init 4 {t4:.2f} s, "
        f"ratio {t50 / t4:.1f}x (median of {a.rounds})"
    )


if __name__ == "__main__":
    main()
