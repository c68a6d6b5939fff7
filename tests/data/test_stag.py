"""The STAG loader and splits, on small files written in the real format."""

from pathlib import Path

import numpy as np
import pytest
import scipy.io

from tactile_tune.data.glove_synth import generate
from tactile_tune.data.stag import SPLITS, TEST, TRAIN, VAL, load_stag, partition
from tactile_tune.errors import InputError
from tests.data import bombs


def _hand_made_fields(n_rec: int = 4, per_rec: int = 10) -> dict:
    """A tiny file by hand: 2 objects x 2 recordings (recording 1 and 3 are test)."""
    n = n_rec * per_rec
    rng = np.random.default_rng(0)
    pressure = np.full((n, 32, 32), 510, np.int16)
    pressure[:, 4:8, 4:8] = rng.integers(480, 700, (n, 4, 4))
    rec = np.repeat(np.arange(n_rec), per_rec)
    valid = np.tile(np.arange(per_rec) >= 2, n_rec)
    return {
        "pressure": pressure,
        "objectId": (rec // 2).astype(np.float64),  # MATLAB stores ids as double
        "recordingId": rec.astype(np.float64),
        "batchId": np.zeros(n),
        "splitId": (rec % 2).astype(np.float64),
        "hasValidLabel": valid,
        "isBalanced": valid & np.tile(np.arange(per_rec) % 2 == 0, n_rec),
        "isGrasp": valid,
        "isTransition": ~valid,
        "frame": np.tile(np.arange(per_rec), n_rec).astype(np.float64),
        "ts": np.tile(np.arange(per_rec) / 7.0, n_rec),
        "objects": np.array(["empty_hand", "ball"], dtype=object),
        "recordings": np.array([f"r{i}" for i in range(n_rec)], dtype=object),
        "splits": np.array(["train", "test"], dtype=object),
        "batches": np.array(["b0"], dtype=object),
    }


@pytest.fixture(scope="module")
def synth_path(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("stag") / "smoke.mat"
    generate(path, seed=0, frames_per_recording=24)
    return path


@pytest.fixture(scope="module")
def synth(synth_path):
    return load_stag(synth_path)


def test_hand_made_file_loads(tmp_path):
    path = tmp_path / "metadata.mat"
    scipy.io.savemat(path, _hand_made_fields())
    ds = load_stag(path)
    assert ds.x.shape == (40, 32, 32) and ds.x.dtype == np.float32
    assert ds.y.dtype == np.int64 and ds.split.dtype == np.int8 and ds.valid.dtype == bool
    assert ds.mask.sum() == 16 and ds.mask[4:8, 4:8].all()
    assert ds.classes == ("empty_hand", "ball") and ds.n_classes == 2
    assert ds.source == "metadata.mat" and len(ds.fingerprint) == 12
    np.testing.assert_array_equal(ds.split, np.repeat([0, 1, 0, 1], 10))
    assert ds.x.min() == 0.0 and ds.x.max() == 1.0
    assert not ds.x[:, ~ds.mask].any()  # padding zeroed
    raw = _hand_made_fields()["pressure"][:, 4:8, 4:8].astype(np.float32)
    np.testing.assert_allclose(ds.x[:, 4:8, 4:8], np.clip((raw - 500) / 150, 0, 1))


def test_the_papers_normalisation_is_an_option(tmp_path):
    path = tmp_path / "metadata.mat"
    scipy.io.savemat(path, _hand_made_fields())
    ds = load_stag(path, normalization="paper")
    raw = _hand_made_fields()["pressure"][:, 4:8, 4:8].astype(np.float32)
    np.testing.assert_allclose(ds.x[:, 4:8, 4:8], np.clip((raw - 500) / 524, 0, 1))
    assert ds.normalization == "paper" and load_stag(path).normalization == "stag"
    with pytest.raises(InputError, match="unknown normalization 'linear'"):
        load_stag(path, normalization="linear")


def test_synthetic_file_format(synth_path, synth):
    raw = scipy.io.loadmat(synth_path, struct_as_record=False, squeeze_me=True)
    assert raw["pressure"].dtype == np.int16
    assert synth.mask.sum() == 548
    assert np.all(raw["pressure"][:, ~synth.mask] == 510)
    assert 0.0 <= synth.x.min() and synth.x.max() <= 1.0
    assert synth.n_classes == 27 and synth.classes[0] == "empty_hand"
    assert set(raw) >= {"batchId", "isGrasp", "isTransition", "ts", "batches", "recordings"}
    assert list(raw["splits"]) == ["train", "test"]


def test_missing_field(tmp_path):
    fields = _hand_made_fields()
    del fields["objectId"]
    scipy.io.savemat(tmp_path / "m.mat", fields)
    with pytest.raises(InputError, match="missing field 'objectId'"):
        load_stag(tmp_path / "m.mat")


def test_nonexistent_file(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_stag(tmp_path / "nope.mat")


def test_truncated_and_corrupt_files(tmp_path, synth_path):
    data = synth_path.read_bytes()
    broken = {"trunc.mat": data[: len(data) // 3], "junk.mat": b"not a mat file" * 50, "empty.mat": b""}
    for name, content in broken.items():
        (tmp_path / name).write_bytes(content)
        with pytest.raises(InputError) as err:
            load_stag(tmp_path / name)
        assert "\n" not in str(err.value)


def _stag_bomb(path: Path, frames: int, fill: int | None) -> Path:
    """The hand-made file's fields with a 'pressure' of ``frames`` maps (``fill`` bytes of zeros held)."""
    small = _hand_made_fields()
    del small["pressure"]
    return bombs.mat(path, small, {"pressure": ((frames, 32, 32), fill)})


def test_a_compressed_bomb_is_refused_before_it_is_inflated(tmp_path):
    # 160 MB of zeros in 0.7 MB, with 40 labels for 20000 frames: it was inflated first.
    path = _stag_bomb(tmp_path / "bomb.mat", 20_000, None)
    message, peak, seconds = bombs.refusal(load_stag, path)
    assert f"data file {path} has 'objectId' of shape" in message and "expected (20000,)" in message
    assert peak < 100 * 2**20 and seconds < 1  # scipy's reader keeps 58 MB of buffers whatever the file


def test_a_file_declaring_more_than_4_gib_is_refused_unread(tmp_path):
    # Every field agrees on 600000 frames, so the declared total is what refuses it; scipy
    # allocated 4 GiB (what the data's tag declares) before it found the data missing.
    fields = {
        k: np.zeros(600_000) for k in ("objectId", "recordingId", "splitId", "hasValidLabel", "isBalanced", "frame")
    }
    fields.update({k: _hand_made_fields()[k] for k in ("objects", "recordings", "splits")})
    path = bombs.mat(tmp_path / "huge.mat", fields, {"pressure": ((600_000, 32, 32), 1000)})
    message, peak, _ = bombs.refusal(load_stag, path)
    assert message == (
        f"data file {path} has 'pressure' of declared shape (600000, 32, 32) (4.6 GiB); "
        f"a glove data file may hold at most 4.0 GiB"
    )
    assert peak < 100 * 2**20


def test_only_the_fields_used_are_read(tmp_path):
    # The real file holds more fields than the loader uses; a big one among them is not loaded.
    path = tmp_path / "extra.mat"
    fields = _hand_made_fields()
    bombs.mat(path, fields, {"ts_big": ((20_000, 1000), None)})
    _, peak, _ = bombs.measure(load_stag, path)
    assert peak < 100 * 2**20


def test_one_frame_file(tmp_path):
    # squeeze_me turns a one-frame file into a (32, 32) map and scalars; the loader undoes that.
    fields = {k: (v[:1] if isinstance(v, np.ndarray) and k not in ("objects", "recordings", "splits", "batches") else v)
              for k, v in _hand_made_fields().items()}  # fmt: skip
    fields["objects"] = np.array(["empty_hand"], dtype=object)
    scipy.io.savemat(tmp_path / "one.mat", fields)
    ds = load_stag(tmp_path / "one.mat")
    assert ds.x.shape == (1, 32, 32) and ds.y.shape == (1,) and ds.classes == ("empty_hand",)


@pytest.mark.parametrize(
    "change",
    [
        {"pressure": np.zeros((40, 16, 16), np.int16)},
        {"pressure": np.zeros((40, 32), np.int16)},
        {"objectId": np.zeros(39)},
        {"frame": np.zeros((40, 2))},
        {"pressure": np.full((40, 32, 32), np.nan)},
        {"objects": np.array([1.0, 2.0])},  # not names
        {"objectId": np.full(40, 5.0)},  # outside the 2 object names
        {"recordingId": np.full(40, -1.0)},
        {"frame": np.full(40, 0.5)},
        {"splits": np.array(["a", "b"], dtype=object)},
        {"splitId": np.tile([0.0, 1.0], 20)},  # a recording in both splits
    ],
)
def test_bad_shapes_and_ids(tmp_path, change):
    fields = _hand_made_fields() | change
    scipy.io.savemat(tmp_path / "bad.mat", fields)
    with pytest.raises(InputError):
        load_stag(tmp_path / "bad.mat")


def test_by_recording_has_no_leakage(synth):
    part = partition(synth)
    assert part.dtype == np.int8
    assert np.all(part[~synth.valid] == -1) and np.all(part[synth.valid] >= 0)
    test_recs = set(synth.recording[part == TEST])
    fit_recs = set(synth.recording[(part == TRAIN) | (part == VAL)])
    assert test_recs and fit_recs and not test_recs & fit_recs
    assert np.all(synth.split[part == VAL] == 0) and np.all(synth.split[part == TEST] == 1)
    for r in np.unique(synth.recording[part == VAL]):  # val is the tail of each train recording
        frames = synth.frame[synth.recording == r]
        p = part[synth.recording == r]
        assert frames[p == VAL].min() > frames[p == TRAIN].max()
    np.testing.assert_array_equal(part, partition(synth, "by_recording", seed=7))


def test_by_recording_val_fraction(synth):
    part = partition(synth, val_fraction=0.25)
    fit = (part == TRAIN) | (part == VAL)
    assert abs((part == VAL).sum() / fit.sum() - 0.25) < 0.05
    assert not (partition(synth, val_fraction=0.0) == VAL).any()


def test_random_712_proportions(synth):
    part = partition(synth, "random_712", seed=0)
    assert np.all(part[~synth.valid] == -1)
    usable = part[synth.valid]
    shares = np.bincount(usable, minlength=3) / len(usable)
    np.testing.assert_allclose(shares, [0.7, 0.1, 0.2], atol=0.03)
    for c in range(synth.n_classes):  # exact cut on the balanced frames of every class
        b = part[synth.balanced & (synth.y == c)]
        assert abs(np.mean(b == TRAIN) - 0.7) < 0.05
    assert not np.array_equal(part, partition(synth, "random_712", seed=1))
    np.testing.assert_array_equal(part, partition(synth, "random_712", seed=0))


def test_holdout_recording_validates_on_a_whole_training_recording_per_object(synth):
    part = partition(synth, "holdout_recording")
    np.testing.assert_array_equal(part == TEST, partition(synth) == TEST)  # test as by_recording
    for c in range(synth.n_classes):
        mine = synth.y == c
        val = set(synth.recording[mine & (part == VAL)])
        train = set(synth.recording[mine & (part == TRAIN)])
        fit = sorted(set(synth.recording[mine & synth.valid & (synth.split == 0)]))
        assert val == {fit[-1]} and train == set(fit[:-1]) and train, (c, val, train)
    # every object in every partition, by balanced frames
    for k in (TRAIN, VAL, TEST):
        assert set(synth.y[synth.balanced & (part == k)]) == set(range(synth.n_classes))
    np.testing.assert_array_equal(part, partition(synth, "holdout_recording", seed=7))


def test_holdout_recording_needs_two_training_recordings_of_each_object(tmp_path):
    # the hand-made file: one training recording per object
    scipy.io.savemat(tmp_path / "metadata.mat", _degenerate(lambda f: None))
    ds = load_stag(tmp_path / "metadata.mat")
    with pytest.raises(InputError) as err:
        partition(ds, "holdout_recording")
    assert str(err.value).startswith("data file metadata.mat: split holdout_recording needs two training"), err.value
    assert "\n" not in str(err.value)


def test_unknown_split_kind(synth):
    assert SPLITS == ("by_recording", "random_712", "holdout_recording")
    with pytest.raises(InputError, match="unknown split kind"):
        partition(synth, "by_frame")
    with pytest.raises(InputError, match="val_fraction"):
        partition(synth, val_fraction=1.5)


# --------------------------------------------------------------------------- degenerate partitions
# Files that load but cannot carry the protocol.  Before the check, the first one (every
# recording in the training split) started a sweep whose every trial failed in scoring
# (``torch.cat(): expected a non-empty list of Tensors``), with a traceback and exit 1.


def _degenerate(change) -> dict:
    """The hand-made file with 16 frames a recording (so each training recording's tail holds a
    balanced validation frame), changed by ``change(fields)``."""
    fields = _hand_made_fields(per_rec=16)
    change(fields)
    return fields


def _set(key, value):
    return lambda f: f.__setitem__(key, value)


def _where(key, mask_of, value):
    """Set ``fields[key]`` to ``value`` where ``mask_of(fields)`` holds."""

    def change(f):
        v = np.asarray(f[key]).copy()
        v[mask_of(f)] = value
        f[key] = v

    return change


def _rec(*ids):
    return lambda f: np.isin(f["recordingId"], ids)


_NO_TEST = "leaves the test partition without a balanced frame"
_ONE_BALL = lambda f: (f["objectId"] == 1) & ~((f["recordingId"] == 2) & (f["frame"] == 2))  # noqa: E731
DEGENERATE = [
    # (change, split, message)
    (_set("splitId", np.zeros(64)), "by_recording", f"{_NO_TEST} (no recording has splitId 'test')"),
    (_where("isBalanced", _rec(1, 3), False), "by_recording", f"{_NO_TEST} (its test recordings hold none)"),
    (_where("splitId", _rec(3), 0.0), "by_recording", "leaves class 'ball' without a balanced test frame"),
    (_where("splitId", _rec(2), 1.0), "by_recording", "leaves class 'ball' without a balanced training frame"),
    (
        _set("objects", np.array(["empty_hand", "ball", "cup", "pen"], dtype=object)),
        "by_recording",
        "leaves class 'cup' and 1 more without a balanced training frame",
    ),
    (
        _where("isBalanced", lambda f: f["frame"] >= 14, False),
        "by_recording",
        "leaves the validation partition without a balanced frame",
    ),
    (_set("isBalanced", np.zeros(64, bool)), "by_recording", "leaves the training partition without a balanced frame"),
    (_set("hasValidLabel", np.zeros(64, bool)), "random_712", "leaves the training partition without a balanced frame"),
    # random_712 cuts each class's balanced frames 7:1:2: one frame of 'ball' goes to training only.
    (_where("isBalanced", _ONE_BALL, False), "random_712", "leaves class 'ball' without a balanced test frame"),
]


@pytest.mark.parametrize("change, split, message", DEGENERATE, ids=[d[2][:50] for d in DEGENERATE])
def test_a_file_whose_partitions_cannot_carry_the_protocol_is_refused(tmp_path, change, split, message):
    scipy.io.savemat(tmp_path / "metadata.mat", _degenerate(change))
    ds = load_stag(tmp_path / "metadata.mat")  # it loads: the file itself is well formed
    with pytest.raises(InputError) as err:
        partition(ds, split)
    assert str(err.value).startswith(f"data file metadata.mat: split {split} {message}"), str(err.value)
    assert "\n" not in str(err.value)


def test_the_hand_made_file_with_validation_frames_passes_both_splits(tmp_path):
    """by_recording and random_712 (holdout_recording needs two training recordings an object,
    which this file does not have: the test above refuses it)."""
    scipy.io.savemat(tmp_path / "metadata.mat", _degenerate(lambda f: None))
    ds = load_stag(tmp_path / "metadata.mat")
    for split in ("by_recording", "random_712"):
        part = partition(ds, split)
        for which in (TRAIN, VAL, TEST):
            assert (ds.balanced & (part == which)).any()


def test_without_validation_asked_for_an_empty_validation_is_fine(synth):
    assert not (partition(synth, val_fraction=0.0) == VAL).any()
