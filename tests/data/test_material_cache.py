"""The synthetic material cache is ours: a damaged or swapped one is rebuilt, with the warning
the README promises ("Damaged caches of our own ... are rebuilt with a warning"), and never
unpickled."""

import pickle

import numpy as np
import pytest

from tactile_tune.data import materials_synth as materials
from tactile_tune.data.materials_synth import synthetic_materials


def _cache(tmp_path):
    ds = synthetic_materials(tmp_path, seed=3, samples_per_class=2, length=100)
    (path,) = tmp_path.glob("materials_*.npz")
    return ds, path


@pytest.mark.parametrize("swap", ["pickled array", "wrong shape", "not a zip"])
def test_a_swapped_cache_is_rebuilt_with_a_warning(tmp_path, capsys, monkeypatch, swap):
    ds, path = _cache(tmp_path)
    capsys.readouterr()
    if swap == "pickled array":  # an object array: loading it would run pickle
        boxed = np.empty(1, dtype=object)
        boxed[0] = {"payload": 1}
        np.savez(path, X=boxed, y=ds.y, classes=np.array(ds.classes))
    elif swap == "wrong shape":  # a valid set of another size under this cache's name
        other = materials.generate_materials(seed=3, samples_per_class=3, length=100)
        np.savez(path, X=other.X, y=other.y, classes=np.array(other.classes))
    else:
        path.write_bytes(b"damaged")
    monkeypatch.setattr(pickle, "loads", lambda *a, **k: pytest.fail("the cache was unpickled"))
    healed = synthetic_materials(tmp_path, seed=3, samples_per_class=2, length=100)
    err = capsys.readouterr().err
    assert healed.fingerprint == ds.fingerprint
    assert err.startswith(f"warning: the material cache {path} ") and err.endswith("; generating it again\n"), err
    assert err.count("\n") == 1
    # ...and the rebuilt file is a good cache again: read without a warning.
    assert synthetic_materials(tmp_path, seed=3, samples_per_class=2, length=100).fingerprint == ds.fingerprint
    assert capsys.readouterr().err == ""
