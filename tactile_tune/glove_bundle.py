"""Everything a glove trial needs from the data, prepared once on the driver.

The bundle travels to the workers once, through Ray's object store
(``tune.with_parameters``); numpy arrays in it are shared read-only, not copied
per trial.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tactile_tune.data.stag import TEST, TRAIN, VAL, GloveDataset, partition
from tactile_tune.frames import SELECTION_VERSION, ClusterSelection, FramePools

EVAL_PARTS = {"val": VAL, "test": TEST}


@dataclass(frozen=True)
class GloveBundle:
    x: np.ndarray  # (F, 32, 32) float32, normalised
    y: np.ndarray  # (F,) int64
    classes: tuple[str, ...]
    pools: dict[str, FramePools]  # "train", "val", "test"
    clusters: dict[tuple[int, str], np.ndarray]  # (N, "val"|"test") -> (M, N) chosen frames
    cluster_files: dict[int, list[Path]]  # N -> the cached K-means artifacts (.npz, .json)

    @property
    def n_classes(self) -> int:
        return len(self.classes)


def prepare_bundle(
    ds: GloveDataset, split: str, n_values: set[int], seed: int, eval_per_class: dict[str, int | None], cache_dir: Path
) -> GloveBundle:
    """Partition the frames, build the pools and fit the K-means selections.

    The K-means fits are cached under ``cache_dir`` by data fingerprint, split,
    partition and N, so a sweep (or a resumed one) fits each recording once.
    """
    part = partition(ds, split, seed=seed)
    pools = {"train": FramePools.build(ds.recording, ds.valid, ds.balanced, part, TRAIN)}
    for name, which in EVAL_PARTS.items():
        full = FramePools.build(ds.recording, ds.valid, ds.balanced, part, which)
        pools[name] = full.subsample(eval_per_class.get(name), ds.y, seed)
    clusters, files = {}, {}
    for name in EVAL_PARTS:
        for n, (sel, path) in cluster_selections(
            ds, pools[name], sorted(n_values), name, split, seed, cache_dir
        ).items():
            clusters[(n, name)] = sel.chosen
            files.setdefault(n, []).extend([path, path.with_suffix(".json")])
    return GloveBundle(ds.x, ds.y, ds.classes, pools, clusters, files)


def cluster_artifact_path(
    cache_dir: Path, ds: GloveDataset, split: str, name: str, n: int, seed: int, n_anchors: int
) -> Path:
    norm = "" if ds.normalization == "stag" else f"-{ds.normalization}"
    return (
        cache_dir
        / "kmeans"
        / f"{ds.fingerprint}{norm}-{split}-s{seed}-a{n_anchors}-{SELECTION_VERSION}"
        / f"{name}_N{n}.npz"
    )


def cluster_selections(
    ds: GloveDataset, pools: FramePools, n_values: list[int], name: str, split: str, seed: int, cache_dir: Path
) -> dict[int, tuple[ClusterSelection, Path]]:
    """The K-means selections of one partition for every N, from the cache or fitted now."""
    paths = {n: cluster_artifact_path(cache_dir, ds, split, name, n, seed, len(pools.anchors)) for n in n_values}
    cached = {n: ClusterSelection.cached(p, n, pools.anchors) for n, p in paths.items()}
    missing = [n for n, sel in cached.items() if sel is None]
    fitted = ClusterSelection.fit(ds.x, ds.recording, pools, missing, seed, ds.mask) if missing else {}
    for n in fitted:
        fitted[n].save(paths[n].parent, paths[n].stem)
    return {n: (fitted[n] if cached[n] is None else cached[n], path) for n, path in paths.items()}
