"""The material paper's figures, drawn from numbers the nshot report has computed: the
accuracy-against-n curve (section IV-D), the regularisation strength (Fig. 5) and the t-SNE of
the task features (Fig. 6), whose embedding is computed here."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_curve(cell: dict[tuple[str, int], dict], methods: tuple[str, ...], ns: list[int], path: Path) -> None:
    """Each method's mean accuracy over splits against n, with its 95% interval; ``cell`` maps
    (method, n) to Table I's row (``mean``, ``ci95``, fractions)."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for m in methods:
        ax.errorbar(
            ns,
            [100 * cell[(m, n)]["mean"] for n in ns],
            yerr=[0 if math.isnan(cell[(m, n)]["ci95"]) else 100 * cell[(m, n)]["ci95"] for n in ns],
            marker="o",
            ms=3,
            capsize=3,
            label=m,
        )
    ax.axhline(90, color="grey", ls=":", lw=1, label="90%")
    if ns[-1] / ns[0] > 20:
        ax.set_xscale("log")
    ax.set_ylim(0, 100)
    ax.set_xlabel("shots n per class")
    ax.set_ylabel("6-way accuracy (%)")
    ax.set_title("OL-mean and NK against n (paper section IV-D), 95% CI")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    _save(fig, path)


def plot_strength(curve: dict[float, float], default: tuple[float, float] | None, path: Path) -> None:
    """OL-mean's accuracy against its L2 strength over the computed one, with OL's default
    (geometric-mean factor, accuracy) from the knowledge-set search where it was recorded."""
    fs = list(curve)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.semilogx(fs, [100 * curve[f] for f in fs], marker="o", color="C0", label="OL-mean")
    ax.axvline(1.0, color="red", ls="--", lw=1)
    if 1.0 in curve:
        ax.plot([1.0], [100 * curve[1.0]], "x", color="red", ms=12, mew=3, label="computed s = 1/(2 sigma^2)")
    if default is not None:
        ax.plot([default[0]], [100 * default[1]], "x", color="green", ms=12, mew=3, label="default (knowledge search)")
    ax.set_xlabel("L2 strength / computed s")
    ax.set_ylabel("OL-mean accuracy (%)")
    ax.set_title("OL-mean against the regularisation strength (paper Fig. 5)")
    ax.legend()
    ax.grid(alpha=0.3)
    _save(fig, path)


def tsne_embedding(features: np.ndarray) -> np.ndarray:
    """scikit-learn's t-SNE of the features in 2-D, seeded, its perplexity capped for few points."""
    from sklearn.manifold import TSNE

    perplexity = min(30.0, (len(features) - 1) / 3)
    return TSNE(n_components=2, perplexity=perplexity, init="pca", random_state=0).fit_transform(features)


def plot_tsne(panels: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]], path: Path) -> None:
    """One panel per (title, features, labels, class names): the features' t-SNE, by class."""
    fig, axes = plt.subplots(1, len(panels), figsize=(10, 4.5))
    for ax, (title, feats, labels, classes) in zip(np.atleast_1d(axes), panels):
        emb = tsne_embedding(feats)
        for c in np.unique(labels):
            ax.scatter(*emb[labels == c].T, s=8, label=str(classes[c]))
        ax.set_title(title)
        ax.legend(fontsize=6, markerscale=2)
    fig.suptitle("t-SNE of task-class features u (paper Fig. 6)")
    _save(fig, path)


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
