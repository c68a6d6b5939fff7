"""How hard the synthetic material set is for plain classifiers (the difficulty table of
docs/data_materials.md).

Question: how well do plain classifiers do on the synthetic material set, v1 and v2?

Answer (2026-12-17, seed 0, 200 6-way episodes over all 36 classes): Euclidean 1-NN on v2 reaches
27.8% (1-shot) and 38.2% (5-shot) on the raw signal, and 60.2% and 77.2% on the log PSD (v1: 74.9%
and 90.5%); logistic regression on the log PSD reaches 76.1% on v2 against 92.8% on v1.  The
classes can be learned, but one shot leaves them confusable (table in docs/data_materials.md).

Plain 1-NN (Euclidean) on N-way n-shot episodes drawn from all 36 classes: every other sample
of an episode's classes is a query.  Two feature sets: the raw signal (every 4th value, all 16
taxels) and the log Welch PSD (nperseg 128, mean over the taxels).  Then, for scale, a
logistic regression on the standardised log PSD, trained on 80 samples per class and tested on
the other 20, over all 36 classes.  Prints the generation time too.

    python studies/materials_difficulty.py [--episodes 200] [--way 6] [--shots 1,5] [--seed 0]
        [--generator path/to/materials.py]   # e.g. the v1 generator from `git show`
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time

import numpy as np
from scipy.signal import welch
from sklearn.linear_model import LogisticRegression
from sklearn.preprocessing import StandardScaler


def load_generator(path: str | None):
    if not path:
        from tactile_tune.data import materials_synth

        return materials_synth
    spec = importlib.util.spec_from_file_location("materials_under_test", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def features(X: np.ndarray) -> dict[str, np.ndarray]:
    raw = X[:, ::4].reshape(len(X), -1)
    _, p = welch(X.reshape(X.shape[0], X.shape[1], -1), fs=750.0, nperseg=128, axis=1)
    return {"raw signal (every 4th value)": raw, "log Welch PSD, mean over taxels": np.log(p.mean(axis=2) + 1e-6)}


def episode_1nn(F: np.ndarray, y: np.ndarray, way: int, shots: int, episodes: int, seed: int) -> tuple[float, float]:
    """Mean accuracy over episodes and its 95% half-width (1.96 s.d. / sqrt(episodes))."""
    rng = np.random.default_rng([seed, way, shots])
    classes = np.unique(y)
    accs = []
    for _ in range(episodes):
        chosen = rng.choice(classes, way, replace=False)
        sx, sy, qx, qy = [], [], [], []
        for new, c in enumerate(chosen):
            idx = rng.permutation(np.flatnonzero(y == c))
            sx.append(F[idx[:shots]])
            sy += [new] * shots
            q = idx[shots:][::2]
            qx.append(F[q])
            qy += [new] * len(q)
        sx, qx = np.concatenate(sx), np.concatenate(qx)
        d = (qx**2).sum(1)[:, None] + (sx**2).sum(1)[None, :] - 2.0 * qx @ sx.T
        accs.append(float((np.asarray(sy)[np.argmin(d, axis=1)] == np.asarray(qy)).mean()))
    accs = np.asarray(accs)
    return float(accs.mean()), float(1.96 * accs.std() / np.sqrt(len(accs)))


def logistic(F: np.ndarray, y: np.ndarray, train_per_class: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    train = np.zeros(len(y), bool)
    for c in np.unique(y):
        train[rng.permutation(np.flatnonzero(y == c))[:train_per_class]] = True
    scaler = StandardScaler().fit(F[train])
    clf = LogisticRegression(max_iter=2000).fit(scaler.transform(F[train]), y[train])
    return float(clf.score(scaler.transform(F[~train]), y[~train]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--way", type=int, default=6)
    ap.add_argument("--shots", default="1,5")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--generator")
    a = ap.parse_args()
    mod = load_generator(a.generator)
    t = time.perf_counter()
    ds = mod.generate_materials(seed=a.seed)
    gen_s = time.perf_counter() - t
    print(f"generator v{mod.GENERATOR_VERSION}, seed {a.seed}: {ds.X.shape} generated in {gen_s:.1f} s")
    shots = [int(s) for s in a.shots.split(",")]
    feats = features(ds.X)
    print(f"{a.way}-way episodes from all 36 classes, {a.episodes} episodes, plain 1-NN (±95% CI):")
    print("| features | " + " | ".join(f"{n}-shot" for n in shots) + " |")
    for name, F in feats.items():
        cells = [episode_1nn(F, ds.y, a.way, n, a.episodes, a.seed) for n in shots]
        print(f"| {name} | " + " | ".join(f"{m:.1%} ±{h:.1%}" for m, h in cells) + " |")
    psd = feats["log Welch PSD, mean over taxels"]
    acc = logistic(psd, ds.y, 80, a.seed)
    print(f"logistic regression, log PSD, 80 train / 20 test per class, 36 classes: {acc:.1%}")


if __name__ == "__main__":
    main()
