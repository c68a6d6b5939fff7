"""Choosing the N input frames of a sample (``docs/protocol_glove.md``, "Input samples").

A sample is an *anchor* (a balanced frame) plus N-1 other valid frames of the
same recording and the same partition (train, val or test), so that a sample
never mixes frames across the split.  Two selections:

* :func:`random_selection`: the others are drawn uniformly from the recording's
  other frames, without replacement and never the anchor again, as the STAG
  reference code draws them (with replacement only where a recording has fewer
  than N frames); redrawn every epoch;
* :class:`ClusterSelection`: the STAG code's ``ObjectClusterDataset`` recipe.
  Per recording: PCA(8) (scikit-learn), the whole embedding scaled by one global
  minimum and maximum (not per component: that would give the last component,
  about 1% of the variance, the weight of the first), KMeans(k=N, k-means++,
  n_init=50); for each anchor, one random frame from each of the N-1 clusters
  other than the anchor's, in shuffled order.  Fitted once per recording and N,
  cached on disk, and kept as the "K-means cluster artifacts" that MLflow records.

Index arrays are of shape (M, N) with the anchor in column 0.
"""

from __future__ import annotations

import json
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from sklearn.cluster import KMeans
from sklearn.decomposition import PCA
from threadpoolctl import threadpool_limits

from tactile_tune.files import atomic_write, make_dir

PCA_COMPONENTS = 8
KMEANS_INITS = 50  # the STAG code's n_init
# Names the selection recipe in cache keys and records: a cache fitted by another recipe
# (before 2026-12-15: per-component scaling, n_init 4, unshuffled picks) is never reused.
SELECTION_VERSION = "stag-1"


@dataclass(frozen=True)
class FramePools:
    """The anchors of one partition and, per recording, its pool of valid frames.

    ``pool`` holds frame indices grouped by recording; the pool of anchor ``i``
    is ``pool[start[i] : start[i] + count[i]]``.
    """

    anchors: np.ndarray  # (M,) frame indices of the balanced frames
    pool: np.ndarray  # (P,) valid frame indices, grouped by recording
    start: np.ndarray  # (M,) offset of each anchor's recording in ``pool``
    count: np.ndarray  # (M,) size of that pool
    own: np.ndarray  # (M,) the anchor's own offset within that pool

    @classmethod
    def build(
        cls, recording: np.ndarray, valid: np.ndarray, balanced: np.ndarray, part: np.ndarray, which: int
    ) -> FramePools:
        pool = np.flatnonzero(valid & (part == which))
        pool = pool[np.argsort(recording[pool], kind="stable")]
        recs, first, sizes = np.unique(recording[pool], return_index=True, return_counts=True)
        anchors = np.flatnonzero(balanced & valid & (part == which))
        slot = np.searchsorted(recs, recording[anchors])
        where = np.empty(len(recording), dtype=np.int64)
        where[pool] = np.arange(len(pool))
        return cls(anchors, pool, first[slot], sizes[slot], where[anchors] - first[slot])

    def subsample(self, per_class: int | None, y: np.ndarray, seed: int) -> FramePools:
        """Keep at most ``per_class`` anchors of each class (a fixed, seeded choice)."""
        if per_class is None:
            return self
        rng = np.random.default_rng(seed)
        keep = np.concatenate(
            [rng.permutation(np.flatnonzero(y[self.anchors] == c))[:per_class] for c in np.unique(y[self.anchors])]
        )
        keep.sort()
        return FramePools(self.anchors[keep], self.pool, self.start[keep], self.count[keep], self.own[keep])


def random_selection(
    pools: FramePools, n_frames: int, rng: np.random.Generator, anchors: np.ndarray | None = None
) -> np.ndarray:
    """(M, N) frame indices: each anchor plus N-1 other frames of its recording's pool.

    The others are distinct and never the anchor (a uniform (N-1)-subset of the
    pool without the anchor, in random order), as the STAG code draws them.  A
    recording with fewer than N frames repeats frames: then the others are drawn
    with replacement from the pool without the anchor (the anchor alone if that is
    all there is).  ``anchors`` optionally picks positions into ``pools.anchors``
    (a minibatch).
    """
    pos = np.arange(len(pools.anchors)) if anchors is None else anchors
    out = np.empty((len(pos), n_frames), dtype=np.int64)
    out[:, 0] = pools.anchors[pos]
    k = n_frames - 1
    if k == 0:
        return out
    others = pools.count[pos] - 1  # frames of the recording other than the anchor
    offsets = np.empty((len(pos), k), dtype=np.int64)
    # Floyd's algorithm, one row per anchor: draw j from [0, top] and take top itself when j
    # was drawn before; that gives every k-subset of [0, others) the same chance.
    for j in range(k):
        top = others - k + j
        r = (rng.random(len(pos)) * (top + 1)).astype(np.int64)
        seen = (offsets[:, :j] == r[:, None]).any(1)
        offsets[:, j] = np.where(seen, top, r)
    short = others < k
    if short.any():  # fewer frames than N: with replacement
        offsets[short] = (rng.random((short.sum(), k)) * np.maximum(others[short, None], 1)).astype(np.int64)
    offsets = rng.permuted(offsets, axis=1)
    offsets += offsets >= pools.own[pos, None]  # skip the anchor's own slot
    alone = others == 0
    offsets[alone] = pools.own[pos][alone, None]
    out[:, 1:] = pools.pool[pools.start[pos, None] + offsets]
    return out


def _embed(feats: np.ndarray, seed: int) -> tuple[PCA, np.ndarray, float, float]:
    """One recording's frames (P, cells) in PCA space, scaled to [0, 1] by one global minimum and
    range, as STAG scales it; also the fitted PCA, that minimum and that range."""
    n_comp = max(1, min(PCA_COMPONENTS, len(feats) - 1, feats.shape[1]))
    pca = PCA(n_components=n_comp, random_state=seed).fit(np.vstack([feats, feats]) if len(feats) < 2 else feats)
    emb = pca.transform(feats)
    lo, span = float(emb.min()), float(emb.max() - emb.min())
    return pca, (emb - lo) / (span if span > 0 else 1.0), lo, span


def _pick_other_clusters(
    frames: np.ndarray, labels: np.ndarray, own: list[int], n: int, rng: np.random.Generator
) -> np.ndarray:
    """(len(own), N-1) frames per anchor: one random frame from each cluster but the anchor's,
    in shuffled order (STAG shuffles it); ``own`` holds each anchor's position in ``frames``."""
    k = min(n, len(frames))
    members = [frames[labels == c] for c in range(k)]
    out = np.empty((len(own), n - 1), dtype=frames.dtype)
    for row, i in enumerate(own):
        # (K-means leaves a cluster empty when a pool repeats one frame.)
        picks = [rng.choice(members[c]) for c in range(k) if c != labels[i] and len(members[c])]
        # Fewer frames than N in the recording: pad with random frames of the pool.
        picks += list(rng.choice(frames, size=n - 1 - len(picks)))
        out[row] = rng.permutation(picks)
    return out


def _fitted_record(pca: PCA, lo: float, span: float, km: KMeans, frames: np.ndarray) -> dict[str, np.ndarray]:
    """What one recording's fit keeps, for the cache and the "K-means cluster artifacts"."""
    return {
        "pca_components": pca.components_.astype(np.float32),
        "pca_mean": pca.mean_.astype(np.float32),
        "explained_variance_ratio": np.nan_to_num(pca.explained_variance_ratio_).astype(np.float32),
        "scale_min": np.float32(lo),
        "scale_range": np.float32(span),
        "centroids": km.cluster_centers_.astype(np.float32),
        "cluster_sizes": np.bincount(km.labels_, minlength=km.n_clusters),
        "inertia": np.float64(km.inertia_),
        "frames": frames,
        "labels": km.labels_,
    }


@dataclass(frozen=True)
class ClusterSelection:
    """The cluster-selected frames of every anchor of one partition, for one N.

    ``chosen`` is the (M, N) index array; ``models`` holds, per recording, the
    fitted PCA basis, the embedding's global minimum and range, centroids and
    cluster sizes.
    """

    n_frames: int
    chosen: np.ndarray
    models: dict[int, dict[str, np.ndarray]]

    @classmethod
    def fit(
        cls, x: np.ndarray, recording: np.ndarray, pools: FramePools, n_values: list[int], seed: int, mask: np.ndarray
    ) -> dict[int, ClusterSelection]:
        """Fit every N in ``n_values`` at once: the PCA of a recording does not depend on N."""
        chosen = {n: np.repeat(pools.anchors[:, None], n, axis=1) for n in n_values}
        models: dict[int, dict[int, dict[str, np.ndarray]]] = {n: {} for n in n_values}
        # One BLAS thread: these matrices are tiny, and thread start-up costs more than the work
        # (docs/benchmarks.md, "K-means cluster selection").
        with threadpool_limits(1), warnings.catch_warnings():
            # A recording of identical frames has zero variance; PCA warns and copes.
            warnings.simplefilter("ignore", RuntimeWarning)
            for s in np.unique(pools.start):
                mine = np.flatnonzero(pools.start == s)
                frames = pools.pool[s : s + pools.count[mine[0]]]
                rec = int(recording[frames[0]])
                pca, z, lo, span = _embed(x[frames][:, mask], seed)  # the active cells only
                where = {f: i for i, f in enumerate(frames)}
                own = [where[a] for a in pools.anchors[mine]]  # each anchor's row of the embedding
                for n in n_values:
                    km = KMeans(
                        n_clusters=min(n, len(frames)), init="k-means++", n_init=KMEANS_INITS, random_state=seed
                    ).fit(z)
                    # Seeded per recording and N, so a pick never depends on what else was fitted.
                    rng = np.random.default_rng([seed, rec, n])
                    chosen[n][mine, 1:] = _pick_other_clusters(frames, km.labels_, own, n, rng)
                    models[n][rec] = _fitted_record(pca, lo, span, km, frames)
        return {n: cls(n, chosen[n], models[n]) for n in n_values}

    def save(self, directory: Path, prefix: str) -> list[Path]:
        """Write ``<prefix>.npz`` (every array) and ``<prefix>.json`` (a readable summary)."""
        make_dir(directory)
        arrays = {"chosen": self.chosen}
        for rec, m in self.models.items():
            arrays.update({f"rec{rec}_{k}": v for k, v in m.items()})
        summary = {
            "n_frames": self.n_frames,
            "pca_components": PCA_COMPONENTS,
            "recordings": {
                str(rec): {
                    "frames": int(len(m["frames"])),
                    "cluster_sizes": m["cluster_sizes"].tolist(),
                    "inertia": float(m["inertia"]),
                    "explained_variance": float(m["explained_variance_ratio"].sum()),
                }
                for rec, m in self.models.items()
            },
        }
        npz, js = directory / f"{prefix}.npz", directory / f"{prefix}.json"
        atomic_write(npz, lambda f: np.savez_compressed(f, **arrays))
        atomic_write(js, lambda f: f.write(json.dumps(summary, indent=1).encode()))
        return [npz, js]

    @classmethod
    def cached(cls, npz: Path, n_frames: int, anchors: np.ndarray) -> ClusterSelection | None:
        """The selection cached at ``npz`` for these anchors, or None to fit it again.

        None also where the cache is damaged (a truncated write, a full disk) or is not this
        selection: it is our cache, so it is rebuilt, with a warning, rather than refused.
        """
        summary = npz.with_suffix(".json")
        if not (npz.is_file() and summary.is_file()):
            return None
        try:
            sel = cls.load(npz)
            json.loads(summary.read_text())
        except Exception as e:  # np.load raises many types for a damaged file; all mean unreadable
            why = f"unreadable ({type(e).__name__}: {str(e).splitlines()[0][:100] if str(e) else ''})"
        else:
            if sel.chosen.shape == (len(anchors), n_frames) and (sel.chosen[:, 0] == anchors).all():
                return sel
            why = "not for these frames"
        print(f"warning: the K-means cache {npz} is {why}; fitting it again", file=sys.stderr, flush=True)
        return None

    @classmethod
    def load(cls, npz: Path) -> ClusterSelection:
        with np.load(npz, allow_pickle=False) as z:
            chosen = z["chosen"]
            models: dict[int, dict[str, np.ndarray]] = {}
            for key in z.files:
                if key.startswith("rec"):
                    rec, name = key[3:].split("_", 1)
                    models.setdefault(int(rec), {})[name] = z[key]
        return cls(chosen.shape[1], chosen, models)
