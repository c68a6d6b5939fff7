"""The synthetic glove generator: format, determinism, balance, caching."""

import numpy as np
import pytest
import scipy.io

from tactile_tune.data import glove_synth
from tactile_tune.data.glove_synth import (
    CLASSES,
    GLOVE_REGIONS,
    N_SENSORS,
    SIZES,
    generate,
    glove_mask,
    synthetic_dataset,
)
from tactile_tune.errors import InputError

N = SIZES["smoke"].frames_per_recording


@pytest.fixture(scope="module")
def raw(tmp_path_factory):
    path = tmp_path_factory.mktemp("synth") / "a.mat"
    generate(path, seed=3, frames_per_recording=N)
    return path, scipy.io.loadmat(path, struct_as_record=False, squeeze_me=True)


def test_layout_has_548_sensors():
    mask = glove_mask()
    assert mask.sum() == N_SENSORS == 548
    assert sum((r1 - r0) * (c1 - c0) for r0, r1, c0, c1 in GLOVE_REGIONS.values()) == 548  # blocks do not overlap
    assert all(c1 - c0 == 3 for name, (_, _, c0, c1) in GLOVE_REGIONS.items() if name != "palm")


def test_fields_and_counts(raw):
    _, m = raw
    n = len(CLASSES) * 3 * N
    assert m["pressure"].shape == (n, 32, 32) and m["pressure"].dtype == np.int16
    for name in ("objectId", "recordingId", "batchId", "splitId", "hasValidLabel", "isBalanced", "isGrasp",
                 "isTransition", "frame", "ts"):  # fmt: skip
        assert m[name].shape == (n,), name
    assert tuple(m["objects"]) == CLASSES and len(CLASSES) == 27
    assert "allen_key_set" in CLASSES and CLASSES[-2:] == ("empty_cola_can", "full_cola_can")
    assert len(m["recordings"]) == 81 and list(m["splits"]) == ["train", "test"]
    rec, split, obj = m["recordingId"], m["splitId"], m["objectId"]
    for o in range(27):  # 3 recordings per object: 2 train, 1 test
        recs = np.unique(rec[obj == o])
        assert len(recs) == 3
        assert sorted(int(split[rec == r][0]) for r in recs) == [0, 0, 1]
    dt = np.diff(m["ts"])[np.diff(rec) == 0]
    assert abs(np.median(dt) - 1 / 7) < 0.01


def test_raw_values(raw):
    _, m = raw
    p, mask = m["pressure"], glove_mask()
    assert np.all(p[:, ~mask] == 510)
    assert np.all(p[:, mask].std(0) > 0)  # every sensor varies, so the loader finds 548 cells
    active = p[:, mask]
    assert 490 <= np.median(active) <= 510 and active.max() <= 1000
    grasps = m["hasValidLabel"].astype(bool) & (m["objectId"] > 0)
    assert np.percentile(active[grasps].max(1), 50) > 560  # grasps show up


def test_labels_flags_and_balance(raw):
    _, m = raw
    for name in ("hasValidLabel", "isBalanced", "isGrasp", "isTransition"):  # savemat writes bool as uint8
        assert set(np.unique(m[name])) <= {0, 1}, name
    valid, bal = m["hasValidLabel"].astype(bool), m["isBalanced"].astype(bool)
    obj, split = m["objectId"], m["splitId"]
    assert not np.any(bal & ~valid)
    assert 0.4 < valid.mean() < 0.85 and not valid[m["frame"] == 0].any()  # the lead-in is invalid
    assert not np.any(m["isTransition"].astype(bool) & valid)
    assert not np.any(m["isGrasp"].astype(bool) & (obj == 0))
    for s in (0, 1):
        counts = np.bincount(obj[bal & (split == s)], minlength=27)
        assert counts.min() == counts.max() > 0


def test_determinism(tmp_path, raw):
    path, m = raw
    generate(tmp_path / "b.mat", seed=3, frames_per_recording=N)
    generate(tmp_path / "c.mat", seed=4, frames_per_recording=N)
    b = scipy.io.loadmat(tmp_path / "b.mat")["pressure"]
    c = scipy.io.loadmat(tmp_path / "c.mat")["pressure"]
    assert m["pressure"].tobytes() == b.tobytes()
    assert (tmp_path / "b.mat").read_bytes() == path.read_bytes()  # whole file, header included
    assert m["pressure"].tobytes() != c.tobytes()


def test_too_few_frames(tmp_path):
    with pytest.raises(InputError, match="frames_per_recording"):
        generate(tmp_path / "x.mat", frames_per_recording=3)


def test_synthetic_dataset_caches(tmp_path, monkeypatch):
    monkeypatch.setitem(SIZES, "tiny", glove_synth.SynthSize(16))
    ds = synthetic_dataset(tmp_path, profile="tiny", seed=1)
    files = list(tmp_path.iterdir())
    assert len(files) == 1 and "tiny" in files[0].name and "seed1" in files[0].name
    assert f"v{glove_synth.GENERATOR_VERSION}" in files[0].name
    assert ds.source == "synthetic" and ds.mask.sum() == 548 and ds.n_classes == 27
    calls = []
    monkeypatch.setattr(glove_synth, "generate", lambda *a, **k: calls.append(a))
    again = synthetic_dataset(tmp_path, profile="tiny", seed=1)
    assert not calls and again.fingerprint == ds.fingerprint


def test_unknown_profile(tmp_path):
    with pytest.raises(InputError, match="unknown synthetic glove profile"):
        synthetic_dataset(tmp_path, profile="huge")


def test_cola_cans_differ_in_force_only():
    empty, full = glove_synth.OBJECTS["empty_cola_can"], glove_synth.OBJECTS["full_cola_can"]
    assert empty[0] == full[0] and empty[2] == full[2] and full[1] > empty[1]
    assert glove_synth.SAME_GEOMETRY == {"full_cola_can": "empty_cola_can"}
    assert all(set(styles) <= set(glove_synth.STYLES) for _, _, styles in glove_synth.OBJECTS.values())


@pytest.mark.parametrize("damage", [b"", b"MATLAB 5.0 MAT-file, cut short"], ids=["empty", "truncated"])
def test_a_damaged_cache_is_generated_again(tmp_path, monkeypatch, capsys, damage):
    monkeypatch.setitem(SIZES, "tiny", glove_synth.SynthSize(16))
    good = synthetic_dataset(tmp_path / "good", profile="tiny", seed=1)
    path = tmp_path / f"glove_synth_v{glove_synth.GENERATOR_VERSION}_tiny_seed1.mat"
    path.write_bytes(damage)  # what a crash or a full disk leaves
    again = synthetic_dataset(tmp_path, profile="tiny", seed=1)
    assert again.fingerprint == good.fingerprint
    assert path.stat().st_size > 1000 and [p.name for p in tmp_path.iterdir() if p.is_file()] == [path.name]
    assert f"warning: the cache {path} is not a readable .mat file" in capsys.readouterr().err
