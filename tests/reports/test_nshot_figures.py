"""The nshot report's figures: each is drawn from the numbers it is given, the t-SNE seeded."""

from __future__ import annotations

import numpy as np

from tactile_tune.reports import nshot_figures as figures


def _features(seed: int = 0):
    rng = np.random.default_rng(seed)
    labels = np.repeat(np.arange(3), 10)
    feats = rng.normal(size=(30, 8)) + 4.0 * labels[:, None]  # three separated clusters
    return feats, labels, np.array(["a", "b", "c"])


def test_the_tsne_is_seeded_and_keeps_separated_classes_apart():
    feats, labels, _ = _features()
    emb = figures.tsne_embedding(feats)
    assert emb.shape == (30, 2) and np.array_equal(emb, figures.tsne_embedding(feats))
    centres = np.stack([emb[labels == c].mean(0) for c in range(3)])
    spread = max(np.linalg.norm(emb[labels == c] - centres[c], axis=1).mean() for c in range(3))
    gaps = [np.linalg.norm(centres[i] - centres[j]) for i in range(3) for j in range(i + 1, 3)]
    assert min(gaps) > spread


def test_each_figure_is_written(tmp_path):
    feats, labels, classes = _features()
    figures.plot_tsne(
        [("one", feats, labels, classes), ("two", feats[::-1], labels[::-1], classes)], tmp_path / "t.png"
    )
    cell = {
        (m, n): {"mean": 0.5 + 0.01 * n, "ci95": float("nan") if n == 1 else 0.05} for m in ("A", "B") for n in (1, 5)
    }
    figures.plot_curve(cell, ("A", "B"), [1, 5], tmp_path / "c.png")
    figures.plot_strength({0.1: 0.6, 1.0: 0.7, 10.0: 0.65}, (0.9, 0.7), tmp_path / "s.png")
    for name in ("t.png", "c.png", "s.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
