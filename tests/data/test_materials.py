"""The material-set loader (.npz / .mat, validated), the synthetic generator and its cache."""

from __future__ import annotations

import errno
import os

import numpy as np
import pytest
import scipy.io
from scipy.signal import welch

from tactile_tune.data.materials import load_materials
from tactile_tune.data.materials_synth import MATERIAL_NAMES, NEAR_TWINS, generate_materials, synthetic_materials
from tactile_tune.errors import InputError
from tests.data import bombs

T = 1000


def _arrays(n_per=3, k=3, t=T):
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 50, (n_per * k, t, 4, 4)).astype(np.float32)
    y = np.repeat(np.arange(k), n_per)
    classes = np.array([f"mat{i}" for i in range(k)])
    return X, y, classes


def _npz(tmp_path, name="set.npz", **arrays):
    path = tmp_path / name
    np.savez(path, **arrays)
    return path


def _error(path) -> str:
    with pytest.raises(InputError) as e:
        load_materials(path)
    msg = str(e.value)
    assert "\n" not in msg
    return msg


# --------------------------------------------------------------------------- loader


def test_npz_round_trip(tmp_path):
    X, y, classes = _arrays()
    ds = load_materials(_npz(tmp_path, X=X, y=y, classes=classes))
    assert ds.X.shape == (9, T, 4, 4) and ds.X.dtype == np.float32
    assert ds.y.dtype == np.int64 and ds.y.tolist() == y.tolist()
    assert ds.classes == ("mat0", "mat1", "mat2")
    assert ds.source == "set.npz"
    np.testing.assert_array_equal(ds.X, X)
    again = load_materials(_npz(tmp_path, "copy.npz", X=X, y=y, classes=classes))
    assert again.fingerprint == ds.fingerprint and len(ds.fingerprint) == 16


def test_integer_samples_are_cast(tmp_path):
    X, y, classes = _arrays()
    ds = load_materials(_npz(tmp_path, X=X.astype(np.int16), y=y.astype(np.int32), classes=classes))
    assert ds.X.dtype == np.float32 and ds.y.dtype == np.int64


def test_unequal_class_counts_are_fine(tmp_path):
    X, _, classes = _arrays()
    y = np.array([0, 0, 1, 1, 1, 1, 2, 2, 2])
    assert load_materials(_npz(tmp_path, X=X, y=y, classes=classes)).n_classes == 3


def test_object_array_needing_pickle(tmp_path):
    X, y, _ = _arrays()
    path = _npz(tmp_path, X=X, y=y, classes=np.array(["a", 1, None], dtype=object))
    assert "pickle" in _error(path)


@pytest.mark.parametrize(
    "shape", [(9, T, 16), (9, T, 4, 3), (9, T, 4, 4, 1), (9, 8, 4, 4)], ids=["flat", "grid", "5d", "short"]
)
def test_wrong_shape(tmp_path, shape):
    _, y, classes = _arrays()
    path = _npz(tmp_path, X=np.zeros(shape, np.float32), y=y, classes=classes)
    assert "shape" in _error(path)


def test_missing_key(tmp_path):
    X, _, classes = _arrays()
    msg = _error(_npz(tmp_path, X=X, classes=classes))
    assert "missing" in msg and "y" in msg


def test_truncated_file(tmp_path):
    X, y, classes = _arrays()
    path = _npz(tmp_path, X=X, y=y, classes=classes)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    assert "corrupt" in _error(path) or "truncated" in _error(path)


def test_garbage_file(tmp_path):
    path = tmp_path / "junk.npz"
    path.write_bytes(b"this is not a zip archive at all")
    assert "junk.npz" in _error(path)


def test_nonexistent(tmp_path):
    assert "not found" in _error(tmp_path / "nope.npz")


def test_unsupported_suffix(tmp_path):
    path = tmp_path / "set.csv"
    path.write_text("1,2,3")
    assert "suffix" in _error(path)


@pytest.mark.parametrize(
    "y, needle",
    [
        (np.array([0, 0, 0, 1, 1, 1, 2, 2, 3]), "0..2"),
        (np.array([0, 0, 0, 1, 1, 1, 2, 2, -1]), "0..2"),
        (np.array([0, 0, 0, 1, 1, 1, 1, 1, 2]), "at least 2"),
        (np.array([0, 0, 1, 1, 2, 2]), "y must have shape"),
        (np.array([0.0, 0, 0, 1, 1, 1, 2, 2, 2.5]), "integer"),
        (np.array(["a"] * 9), "integer"),
    ],
    ids=["too-big", "negative", "singleton-class", "length", "fractional", "strings"],
)
def test_bad_labels(tmp_path, y, needle):
    X, _, classes = _arrays()
    assert needle in _error(_npz(tmp_path, X=X, y=y, classes=classes))


def test_bad_samples_and_names(tmp_path):
    X, y, classes = _arrays()
    X_nan = X.copy()
    X_nan[0, 0, 0, 0] = np.nan
    assert "NaN" in _error(_npz(tmp_path, "a.npz", X=X_nan, y=y, classes=classes))
    assert "numeric" in _error(_npz(tmp_path, "b.npz", X=X.astype(str), y=y, classes=classes))
    assert "unique" in _error(_npz(tmp_path, "c.npz", X=X, y=y, classes=np.array(["a", "a", "b"])))
    assert "string" in _error(_npz(tmp_path, "d.npz", X=X, y=y, classes=np.arange(3)))


@pytest.mark.parametrize("as_cell", [False, True], ids=["char-matrix", "cell-array"])
def test_mat_round_trip(tmp_path, as_cell):
    X, y, _ = _arrays()
    names = ["cotton", "linen_smooth", "cork"]
    classes = np.array(names, dtype=object) if as_cell else np.array(names)
    path = tmp_path / "set.mat"
    scipy.io.savemat(path, {"X": X, "y": y.astype(float), "classes": classes})
    ds = load_materials(path)
    assert ds.classes == tuple(names)
    assert ds.X.shape == X.shape and ds.y.tolist() == y.tolist()
    np.testing.assert_array_equal(ds.X, X)


def test_mat_missing_key_and_corrupt(tmp_path):
    X, y, _ = _arrays()
    path = tmp_path / "set.mat"
    scipy.io.savemat(path, {"X": X, "y": y})
    assert "classes" in _error(path)
    bad = tmp_path / "bad.mat"
    bad.write_bytes(path.read_bytes()[:300])
    assert "bad.mat" in _error(bad)


# A declared shape is checked from the headers, before anything is decompressed or allocated.
_MB = 1 << 20
_SMALL = {"y": ((3,), "i8", None), "classes": ((3,), "U4", None)}


def test_npz_declaring_terabytes_is_refused_unread(tmp_path):
    # 125 TiB declared, 1 kB held: np.load raised MemoryError (a traceback) allocating it.
    path = bombs.npz(tmp_path / "huge.npz", {"X": ((2**31, T, 4, 4), "f4", 1000), **_SMALL})
    message, peak, _ = bombs.refusal(load_materials, path)
    assert message == ("materials file huge.npz: y must have shape (2147483648,), got (3,)")
    assert peak < 20 * _MB
    consistent = bombs.npz(
        tmp_path / "big.npz",
        {"X": ((2**31, T, 4, 4), "f4", 1000), "y": ((2**31,), "i8", 0), "classes": ((3,), "U4", None)},
    )
    message, peak, _ = bombs.refusal(load_materials, consistent)
    assert message.startswith("materials file big.npz: 'X' declares shape (2147483648, 1000, 4, 4) (")
    assert message.endswith("a material set may hold at most 4.0 GiB") and peak < 20 * _MB


@pytest.mark.parametrize("suffix", ["npz", "mat"])
def test_a_compressed_bomb_is_refused_before_it_is_inflated(tmp_path, suffix):
    # 128 MB of zeros in a 0.5 MB file, with 2 labels for 1000 samples: it was inflated
    # (and cast to float32) before the labels were found not to match.
    if suffix == "npz":
        path = bombs.npz(
            tmp_path / "bomb.npz",
            {"X": ((1000, T, 4, 4), "f8", None), "y": ((2,), "i8", None), "classes": ((3,), "U4", None)},
        )
    else:
        path = bombs.mat(
            tmp_path / "bomb.mat",
            {"y": np.zeros(2), "classes": np.array(["a", "b", "c"])},
            {"X": ((1000, T, 4, 4), None)},
        )
    assert path.stat().st_size < _MB
    message, peak, seconds = bombs.refusal(load_materials, path)
    assert message.startswith(f"materials file bomb.{suffix}: y must have shape (1000,), got (")
    assert peak < 100 * _MB and seconds < 1  # scipy's reader keeps 58 MB of buffers whatever the file


def test_mat_declaring_terabytes_is_refused_unread(tmp_path):
    path = bombs.mat(
        tmp_path / "huge.mat",
        {"y": np.zeros(2**20), "classes": np.array(["a", "b"])},
        {"X": ((2**20, 2**20, 4, 4), 1000)},
    )
    message, peak, _ = bombs.refusal(load_materials, path)
    assert message.startswith("materials file huge.mat: 'X' declares shape (1048576, 1048576, 4, 4) (")
    assert peak < 100 * _MB


# --------------------------------------------------------------------------- synthetic


def test_names_and_twins():
    assert len(MATERIAL_NAMES) == 36 == len(set(MATERIAL_NAMES))
    assert ("cotton_fabric", "cotton_fabric_reverse") in NEAR_TWINS
    assert ("linen_smooth", "linen_smooth_reverse") in NEAR_TWINS
    assert all(b == a + "_reverse" for a, b in NEAR_TWINS)


def test_synthetic_shape_and_determinism():
    a = generate_materials(seed=3, samples_per_class=2, length=200)
    b = generate_materials(seed=3, samples_per_class=2, length=200)
    c = generate_materials(seed=4, samples_per_class=2, length=200)
    assert a.X.shape == (72, 200, 4, 4) and a.X.dtype == np.float32
    assert a.y.tolist() == np.repeat(np.arange(36), 2).tolist()
    assert a.classes == MATERIAL_NAMES and a.source == "synthetic"
    np.testing.assert_array_equal(a.X, b.X)
    assert a.fingerprint == b.fingerprint != c.fingerprint
    assert np.isfinite(a.X).all() and a.X.min() >= 0 and a.X.max() > 10


def test_synthetic_cache(tmp_path):
    ds = synthetic_materials(tmp_path, seed=2, samples_per_class=2, length=100)
    files = list(tmp_path.glob("*.npz"))
    assert len(files) == 1 and not list(tmp_path.glob(".materials-*"))
    again = synthetic_materials(tmp_path, seed=2, samples_per_class=2, length=100)
    assert again.fingerprint == ds.fingerprint and again.source == "synthetic"
    assert load_materials(files[0]).fingerprint == ds.fingerprint
    files[0].write_bytes(b"damaged")
    healed = synthetic_materials(tmp_path, seed=2, samples_per_class=2, length=100)
    assert healed.fingerprint == ds.fingerprint


def _log_psd(X: np.ndarray) -> np.ndarray:
    _, p = welch(X.reshape(X.shape[0], X.shape[1], 16), fs=750, nperseg=128, axis=1)
    return np.log(p.mean(axis=2) + 1e-6)


def test_near_twins_are_closer_than_random_pairs():
    ds = generate_materials(seed=0, samples_per_class=5)
    f = _log_psd(ds.X)
    f = (f - f.mean(0)) / (f.std(0) + 1e-9)
    means = np.stack([f[ds.y == c].mean(0) for c in range(36)])
    d = np.linalg.norm(means[:, None] - means[None], axis=-1)
    idx = {n: i for i, n in enumerate(ds.classes)}
    twin = [d[idx[a], idx[b]] for a, b in NEAR_TWINS]
    others = d[np.triu_indices(36, 1)]
    assert max(twin) < np.median(others)
    # ...and the classes are far from trivially separable: twins sit within the
    # typical within-class spread.
    spread = np.mean([np.linalg.norm(f[ds.y == c] - means[c], axis=1).mean() for c in range(36)])
    assert np.mean(twin) < spread


def _disk_full(f):
    f.write(b"half a file")
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_the_material_cache_on_a_full_disk_is_one_line_and_leaves_nothing(tmp_path, monkeypatch):
    import numpy as np

    from tactile_tune.data import materials_synth as materials

    def savez_on_a_full_disk(fh, **arrays):  # the disk, not the cache code, stands in
        _disk_full(fh)

    monkeypatch.setattr(np, "savez", savez_on_a_full_disk)
    with pytest.raises(
        InputError, match=f"^cannot write {tmp_path}/cache/materials_.*\\.npz: no space left on device$"
    ):
        materials.synthetic_materials(tmp_path / "cache", samples_per_class=2)
    assert os.listdir(tmp_path / "cache") == []


def _loo_1nn(F: np.ndarray, y: np.ndarray) -> float:
    """Leave-one-out 1-NN accuracy on z-scored features."""
    F = (F - F.mean(0)) / (F.std(0) + 1e-9)
    sq = (F**2).sum(1)
    d = sq[:, None] + sq[None, :] - 2.0 * F @ F.T
    np.fill_diagonal(d, np.inf)
    return float((y[np.argmin(d, axis=1)] == y).mean())


def _bands() -> list[tuple[float, float]]:
    """Octave and 1/3-octave bands from 10 Hz to Nyquist, and 80-250 Hz, where a finger
    resonance lies (generator v1 put a line per material there)."""
    out = [(80.0, 250.0)]
    for step in (2.0, 2 ** (1 / 3)):
        a = 10.0
        while a < 375.0:
            out.append((a, min(a * step, 375.0)))
            a *= step
    return out


def test_no_narrow_frequency_band_is_a_label_shortcut():
    # v1 gave each material its own constant "finger resonance" line at 80-250 Hz: that band
    # alone gave 0.90 of the full spectrum's leave-one-out 1-NN accuracy here (66% of 73%).
    # The resonance is the sensor's now, the same for all materials: 0.57 (27% of 47%).  The
    # highest band left is the 40-80 Hz octave, where the gratings' fundamentals lie (0.61).
    ds = generate_materials(seed=0, samples_per_class=12)
    f, _ = welch(np.zeros(ds.X.shape[1]), fs=750, nperseg=128)
    F = _log_psd(ds.X)
    full = _loo_1nn(F, ds.y)
    assert full > 0.3  # the classes can be told apart (chance is 1/36)
    ratios = {(a, b): _loo_1nn(F[:, (f >= a) & (f < b)], ds.y) / full for a, b in _bands()}
    (a, b), worst = max(ratios.items(), key=lambda kv: kv[1])
    assert worst < 0.7, f"{a:.0f}-{b:.0f} Hz alone gives {worst:.2f} of the full spectrum's 1-NN accuracy"


def test_no_slow_band_static_level_or_spread_parameter_is_a_label_shortcut():
    """Below the bands above: the spectrum under 10 Hz with no detrending (the settling and the
    force controller's wander live there), the static level and map (each taxel's mean), and each
    generator parameter's per-sample value on its own.  Measured at 12 samples a class: full
    spectrum 0.47; under 10 Hz 0.33 of it, static map 0.20, static level 0.05.  Of the parameters
    spread per sample, the grating period alone tells 35% of samples' classes (materials without
    a grating share period 0) and compliance 17%: none separates the classes alone, so neither is
    widened.  Four parameters (peak_q, harmonic_decay, v_stribeck_mm_s, slip_jitter) and the weft
    ratio are material constants, not spread: they name the class by construction, and the
    signal tests here and above are what bound how much of them a classifier can read."""
    from tactile_tune.data import materials_synth as m

    n = 12
    ds = generate_materials(seed=0, samples_per_class=n)
    full = _loo_1nn(_log_psd(ds.X), ds.y)
    X = ds.X.reshape(ds.X.shape[0], ds.X.shape[1], 16)
    f, p = welch(X, fs=750, nperseg=256, axis=1, detrend=False)
    static = X.mean(axis=1)
    signals = {
        "under 10 Hz": np.log(p[:, f < 10].mean(axis=2) + 1e-9),
        "static map": static,
        "static level": static.mean(axis=1, keepdims=True),
    }
    ratios = {k: _loo_1nn(F, ds.y) / full for k, F in signals.items()}
    assert max(ratios.values()) < 0.7, ratios
    # each spread parameter's per-sample values, drawn as generate_materials draws them first
    params = m._material_params(0)
    per_sample: dict[str, list] = {}
    for k in range(len(MATERIAL_NAMES)):
        q = m._local_params(dict(zip(m._PARAMS, params[k])), n, np.random.default_rng([0, 0xDA7A, k]))
        for name in m._LOCAL_SPREAD:
            per_sample.setdefault(name, []).append(q[name])
    alone = {k: _loo_1nn(np.concatenate(v)[:, None], ds.y) for k, v in per_sample.items()}
    assert max(alone.values()) < 0.5, alone  # no spread parameter names most samples' class
    assert alone["compliance"] < alone["period_mm"]
