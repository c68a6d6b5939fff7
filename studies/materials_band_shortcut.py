"""Is one narrow frequency band of the synthetic material set a label shortcut?

Question: does one narrow band of the synthetic material set's spectrum name the class by itself?

Answer (2026-12-17, seed 0, 36 classes x 20 samples): on generator v1 it did: the 80-250 Hz band
alone gave 72.5% leave-one-out 1-NN accuracy against 79.6% for the whole spectrum, the line of
v1's per-material finger resonance.  So generator v2 gives all materials one resonance; there the
band falls to 28.7% and the full spectrum to 53.2%, the best octave band being 40-80 Hz at 38.3%
(docs/data_materials.md).

Leave-one-out 1-NN accuracy over all 36 classes on the z-scored log Welch PSD
(mean over the 16 taxels), once on the full spectrum and once on each band
alone: octave bands, 1/3-octave bands and the 80-250 Hz band where v1 put its
per-material "finger resonance".  A band that comes close to the full
spectrum is a shortcut: one spectral line names the class.

    python studies/materials_band_shortcut.py [--samples 20] [--length 1000] [--seed 0]
        [--generator path/to/materials.py]   # e.g. the v1 generator from `git show`
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time

import numpy as np
from scipy.signal import welch

FS = 750.0
NPERSEG = 128


def log_psd(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    f, p = welch(X.reshape(X.shape[0], X.shape[1], -1), fs=FS, nperseg=NPERSEG, axis=1)
    return f, np.log(p.mean(axis=2) + 1e-6)


def loo_1nn(F: np.ndarray, y: np.ndarray) -> float:
    F = (F - F.mean(0)) / (F.std(0) + 1e-9)
    sq = (F**2).sum(1)
    d = sq[:, None] + sq[None, :] - 2.0 * F @ F.T
    np.fill_diagonal(d, np.inf)
    return float((y[np.argmin(d, axis=1)] == y).mean())


def bands(step: float, lo: float = 10.0, hi: float = FS / 2) -> list[tuple[float, float]]:
    """Bands [a, a*step) from ``lo`` up to ``hi``."""
    out, a = [], lo
    while a < hi:
        out.append((a, min(a * step, hi)))
        a *= step
    return out


def per_band(f: np.ndarray, F: np.ndarray, y: np.ndarray, edges: list[tuple[float, float]]) -> list[tuple]:
    rows = []
    for a, b in edges:
        sel = (f >= a) & (f < b)
        if sel.any():
            rows.append((a, b, int(sel.sum()), loo_1nn(F[:, sel], y)))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=20, help="samples per class")
    ap.add_argument("--length", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--generator", help="a materials.py to load instead of the installed one")
    a = ap.parse_args()
    if a.generator:
        spec = importlib.util.spec_from_file_location("materials_under_test", a.generator)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod  # dataclasses look their module up there
        spec.loader.exec_module(mod)
    else:
        from tactile_tune.data import materials_synth as mod
    t = time.perf_counter()
    ds = mod.generate_materials(seed=a.seed, samples_per_class=a.samples, length=a.length)
    gen_s = time.perf_counter() - t
    f, F = log_psd(ds.X)
    full = loo_1nn(F, ds.y)
    print(
        f"generator v{mod.GENERATOR_VERSION}, seed {a.seed}, 36 classes x {a.samples} samples, length {a.length} "
        f"(generated in {gen_s:.1f} s); chance {1 / 36:.1%}"
    )
    print(f"full spectrum ({F.shape[1]} bins): LOO 1-NN {full:.1%}")
    for title, edges in (
        ("80-250 Hz", [(80.0, 250.0)]),
        ("octave bands", bands(2.0)),
        ("1/3-octave bands", bands(2 ** (1 / 3))),
    ):
        rows = per_band(f, F, ds.y, edges)
        best = max(r[3] for r in rows)
        print(f"{title}: best {best:.1%} ({best / full:.2f} of full)")
        for lo, hi, k, acc in rows:
            print(f"  {lo:6.1f}-{hi:6.1f} Hz  {k:2d} bins  {acc:6.1%}")


if __name__ == "__main__":
    main()
