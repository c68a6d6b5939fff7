"""Fuzzed inputs: corrupt, truncated, mis-shaped, huge-header and pickled ``.npz``, ``.mat``,
YAML and TOML files, fed to the data loaders and the space-file loader; and well-formed data
files whose partitions cannot carry a protocol (degenerate: no test recordings, a class missing
from a partition...), fed to the loaders and then to the protocol's partition checks.

Each case must end in an InputError, never another exception, within 2 s and 200 MB
(tracemalloc's peak, which counts numpy's buffers, touched or not).  A random byte
change can leave a file that is still valid (a flipped timestamp in a zip); such a case
may load instead, and is counted apart.  The cases come from a fixed seed: the same
every run.
"""

from __future__ import annotations

import datetime
import io
import pickle
import random
import struct
import time
import tracemalloc
import zipfile
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import scipy.io
import yaml

from tactile_tune.data.materials import load_materials
from tactile_tune.data.stag import load_stag, partition
from tactile_tune.errors import InputError
from tactile_tune.search_spaces import nshot, user
from tests.data import bombs

SEED = 20261217
MAX_SECONDS = 2.0
MAX_BYTES = 200 << 20

# --------------------------------------------------------------------------- valid seeds to break


def _npz_bytes(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def _mat_bytes(fields: dict, **kw) -> bytes:
    buf = io.BytesIO()
    scipy.io.savemat(buf, fields, **kw)
    return buf.getvalue()


def _materials(n_classes=7, per=2, t=32) -> dict:
    rng = np.random.default_rng(0)
    return {
        "X": rng.uniform(0, 50, (n_classes * per, t, 4, 4)).astype(np.float32),
        "y": np.repeat(np.arange(n_classes), per),
        "classes": np.array([f"m{i}" for i in range(n_classes)]),
    }


def _stag(n=8) -> dict:
    rec = np.repeat(np.arange(4), n // 4)
    return {
        "pressure": np.full((n, 32, 32), 510, np.int16) + np.arange(n)[:, None, None].astype(np.int16),
        "objectId": (rec // 2).astype(float),
        "recordingId": rec.astype(float),
        "splitId": (rec % 2).astype(float),
        "hasValidLabel": np.ones(n, bool),
        "isBalanced": np.ones(n, bool),
        "frame": np.arange(n).astype(float),
        "objects": np.array(["empty_hand", "ball"], dtype=object),
        "recordings": np.array([f"r{i}" for i in range(4)], dtype=object),
        "splits": np.array(["train", "test"], dtype=object),
    }


SPACE_YAML = """trainable: glove
profile: smoke
repeats: 1
fixed: {epochs: 1, arch: resnet10_v1}
grid: {lr: [0.001, 0.01], batch_size: [32]}
"""
SEARCH_YAML = """trainable: glove
profile: smoke
search: {lr: {loguniform: [1.0e-5, 1.0e-2]}, n_frames: {randint: [1, 2]}, arch: {choice: [resnet18]}}
trials: 3
sampler: random
"""
SPACE_TOML = """trainable = "glove"
profile = "smoke"
repeats = 1
[fixed]
epochs = 1
[grid]
lr = [0.001, 0.01]
batch_size = [32]
"""

# --------------------------------------------------------------------------- mutations


def _truncate(data: bytes, rng: random.Random) -> bytes:
    return data[: rng.randrange(len(data))]


def _flip(data: bytes, rng: random.Random) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randint(1, 8)):
        b[rng.randrange(len(b))] = rng.randrange(256)
    return bytes(b)


def _splice(data: bytes, rng: random.Random) -> bytes:
    at = rng.randrange(len(data))
    return data[:at] + rng.randbytes(rng.randint(1, 64)) + data[at + rng.randint(0, 64) :]


MUTATIONS = (_truncate, _flip, _splice)
_DIMS = (0, 1, 2, 3, 4, 7, 32, 1000, 2**20, 2**31 - 1, 2**40, 2**62)


def _shape(rng: random.Random) -> tuple[int, ...]:
    return tuple(rng.choice(_DIMS) for _ in range(rng.randint(0, 6)))


def _npy_header(rng: random.Random) -> bytes:
    """A ``.npy`` member whose header is broken: a bad version, a huge length, bad text."""
    text = rng.choice(
        [
            "{'descr': '<f4', 'fortran_order': False, 'shape': (-1, 32, 4, 4), }",
            "{'descr': '|O', 'fortran_order': False, 'shape': (2, 32, 4, 4), }",
            "{'descr': '<f4', 'fortran_order': True, 'shape': (2, 32, 4, 4), }",
            "{'descr': '<f4', 'shape': 'many', }",
            "not a dict",
            "__import__('os').system('true')",
            "{'descr': [('a', '<f4'), ('b', '|O')], 'fortran_order': False, 'shape': (2, 32, 4, 4), }",
            "{'descr': '<f4', 'fortran_order': False, 'shape': (2**70, 32, 4, 4), }",
        ]
    ).encode()
    version = rng.choice([(1, 0), (2, 0), (3, 0), (9, 9)])
    length = rng.choice([len(text), 0xFFFF, 2**31, len(text) + 5])
    size = struct.pack("<H" if version == (1, 0) else "<I", min(length, 0xFFFF) if version == (1, 0) else length)
    return b"\x93NUMPY" + bytes(version) + size + text + rng.randbytes(rng.randint(0, 256))


def _zip(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)
    return buf.getvalue()


# --------------------------------------------------------------------------- the cases


def _npz_cases(rng: random.Random, tmp: Path):
    good = _npz_bytes(**_materials())
    for i in range(90):
        yield "npz-mutated", "set.npz", MUTATIONS[i % 3](good, rng)
    for _ in range(30):  # declared shapes and dtypes of every kind, a few kB of data
        members = {
            k: (
                _shape(rng),
                rng.choice(["<f4", "<f8", "<i2", "|u1", "<U8", "|O", "|S4", "<c16", "|b1"]),
                rng.randint(0, 4096),
            )
            for k in ("X", "y", "classes")
            if rng.random() < 0.9
        }
        yield "npz-declared", "set.npz", bombs.npz(tmp / "d.npz", members).read_bytes()
    for _ in range(15):
        good_members = {"y.npy": _npy_bytes(np.zeros(14)), "classes.npy": _npy_bytes(np.array(["a", "b"]))}
        yield "npz-header", "set.npz", _zip({**good_members, "X.npy": _npy_header(rng)})
    pickled = [np.array([{"a": 1}, None], dtype=object), np.array([[1, 2], "x"], dtype=object)]
    for i, obj in enumerate(pickled):
        arrays = _materials()
        arrays[("X", "y", "classes")[i % 3]] = obj
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        yield "npz-pickled", "set.npz", buf.getvalue()
    yield "npz-pickled", "set.npz", pickle.dumps(_materials())
    yield "npz-pickled", "set.npz", _zip({"X.npy": pickle.dumps(np.zeros(3)), "y.npy": b"", "classes.npy": b""})
    yield "npz-other", "set.npz", b""
    yield "npz-other", "set.npz", _npy_bytes(np.zeros((2, 32, 4, 4)))  # a .npy, not a .npz
    yield "npz-other", "set.npz", rng.randbytes(1000)


def _npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def _mat_cases(rng: random.Random, tmp: Path):
    goods = [
        _mat_bytes(_materials()),
        _mat_bytes(_materials(), do_compression=True),
        _mat_bytes(_stag()),
        _mat_bytes(_stag(), do_compression=True),
    ]
    for i in range(80):
        yield "mat-mutated", "set.mat", MUTATIONS[i % 3](goods[i % 4], rng)
    small = {"y": np.zeros(3), "classes": np.array(["a", "b", "c"])}
    stag = {k: v for k, v in _stag(3).items() if k != "pressure"}
    for i in range(30):  # big declared dims (MATLAB's are int32), little data
        shape = tuple(rng.choice([d for d in _DIMS if d < 2**31]) for _ in range(rng.randint(1, 5)))
        name, rest = ("X", small) if i % 2 else ("pressure", stag)
        path = bombs.mat(tmp / "d.mat", rest, {name: (shape, rng.randint(0, 4096))})
        yield "mat-declared", "set.mat", path.read_bytes()
    odd = [
        np.array([]),
        np.zeros((0, 32, 32)),
        np.array(["text"]),
        np.array([{"a": 1}], dtype=object),
        {"s": np.zeros(3)},
        np.array([1 + 2j, 3j]),
        np.ones((2, 2), bool),
        np.array([[np.zeros(2)]], dtype=object),
        np.zeros((3, 1000, 4, 3)),
        np.zeros((2, 33, 32)),
        np.full((3,), np.nan),
        np.array([-1.0, 2.5, 1e300]),
    ]
    for i in range(30):  # a field replaced by something of the wrong kind or shape
        fields = dict(_stag() if i % 2 else _materials())
        fields[rng.choice(sorted(fields))] = rng.choice(odd)
        yield "mat-misshaped", "set.mat", _mat_bytes(fields, do_compression=bool(i % 3))
    v73 = bytearray(_mat_bytes(small))
    v73[124:126] = b"\x00\x02"  # the version of an HDF5-based v7.3 file
    yield "mat-other", "set.mat", bytes(v73)
    v4 = {"X": np.zeros((14, 512)), "y": np.zeros(14), "pressure": np.zeros((3, 32))}  # 2 dimensions at most
    yield "mat-other", "set.mat", _mat_bytes(v4, format="4")
    yield "mat-other", "set.mat", pickle.dumps(_stag())
    yield "mat-other", "set.mat", b""
    yield "mat-other", "set.mat", b"MATLAB 5.0 MAT-file" + rng.randbytes(300)


_VALUES = [
    0,
    -1,
    1,
    2,
    2**31,
    10**30,
    0.5,
    -0.0,
    float("inf"),
    float("nan"),
    1e-320,
    "",
    "x",
    "resnet18",
    "a" * 300,
    True,
    None,
    [],
    [1, 2],
    {},
    {"a": 1},
    datetime.date(2020, 1, 1),
    [[1]],
    {"loguniform": [1e-5, 1e-2]},
    {"randint": [1, 10**12]},
    {"choice": []},
    {"uniform": [0, float("inf")]},
    {"choice": ["resnet18", 3]},
]
_PARAMS = [
    "lr",
    "epochs",
    "batch_size",
    "dropout",
    "n_frames",
    "lr_period",
    "arch",
    "repeats",
    "split",
    "samples_per_epoch",
    "precision",
    "normalization",
    "colour",
]


def _space(rng: random.Random) -> dict:
    """A random space: every key may be missing, of the wrong type, or out of range."""
    spec = {"trainable": rng.choice(["glove", "glove", "nshot", "svm", 3])}
    for key in ("name", "profile", "repeats", "trials", "sampler", "scheduler"):
        if rng.random() < 0.3:
            spec[key] = rng.choice(_VALUES + ["smoke", "tpe", "asha", 3, "ok-name"])
    if rng.random() < 0.5:
        spec["fixed"] = {rng.choice(_PARAMS): rng.choice(_VALUES) for _ in range(rng.randint(0, 3))}
    which = rng.choice(["grid", "search", "both", "neither"])
    if which in ("grid", "both"):
        spec["grid"] = {
            rng.choice(_PARAMS): [rng.choice(_VALUES) for _ in range(rng.randint(0, 4))]
            for _ in range(rng.randint(0, 3))
        }
    if which in ("search", "both"):
        spec["search"] = {rng.choice(_PARAMS): rng.choice(_VALUES) for _ in range(rng.randint(0, 3))}
    return spec


def _text_cases(rng: random.Random):
    for i in range(60):
        base = (SPACE_YAML, SEARCH_YAML)[i % 2].encode()
        yield "yaml-mutated", "s.yaml", MUTATIONS[i % 3](base, rng)
    for i in range(20):
        yield "toml-mutated", "s.toml", MUTATIONS[i % 3](SPACE_TOML.encode(), rng)
    for _ in range(80):
        yield "yaml-structure", "s.yaml", yaml.safe_dump(_space(rng)).encode()
    laughs = "a: &a [x,x,x,x,x,x,x,x,x,x]\n" + "".join(
        f"{c}: &{c} [{', '.join([f'*{p}'] * 10)}]\n" for p, c in zip("abcdefg", "bcdefgh")
    )
    specials = [
        ("s.yaml", "trainable: glove\nfixed: {lr: *h}\n" + laughs),
        ("s.yaml", "trainable: glove\ngrid: &g {lr: [*g]}\n"),  # a recursive mapping
        ("s.yaml", "trainable: glove\ngrid: {lr: " + "[" * 3000 + "]" * 3000 + "}\n"),
        ("s.yaml", "trainable: glove\nrepeats: " + "9" * 5000 + "\n"),
        ("s.yaml", "trainable: !!python/object/apply:os.system ['true']\n"),
        ("s.yaml", "? [a, b]\n: c\n"),
        ("s.yaml", "--- 1\n--- 2\n"),
        ("s.yaml", "# " + "x" * (70 << 10) + "\n"),
        ("s.toml", 'trainable = "glove"\ngrid = {lr = ' + "[" * 3000 + "]" * 3000 + "}\n"),
        ("s.toml", "trainable = 1979-05-27T07:32:00Z\n"),
        ("s.yaml", None),
        ("s.toml", None),  # bytes that are not UTF-8
    ]
    for name, text in specials:
        yield "text-special", name, b"\xff\xfe\x00garbage\x80" if text is None else text.encode()


def glove_protocol(path: Path) -> None:
    """What a glove sweep does with a file before its first trial: load it, partition it (by
    the two splits a file of one training recording an object can carry: holdout_recording's
    refusal of such a file is tests/data/test_stag.py's)."""
    ds = load_stag(path)
    for kind in ("by_recording", "random_712"):
        partition(ds, kind)


def nshot_protocol(path: Path) -> None:
    """What an nshot sweep does with a file before its first trial: load it, check its classes
    against the smoke profile's splits and shots."""
    ds = load_materials(path)
    nshot.check_against_data(nshot.plan("smoke"), ds.n_classes, int(np.bincount(ds.y).min()))


def _good_stag() -> dict:
    """4 recordings of 16 frames (2 objects, one train and one test recording each): every
    partition of both splits holds balanced frames of both objects."""
    return _stag(64)


def _degenerate_stag():
    """Well-formed STAG files whose partitions cannot carry the glove protocol."""
    rec = np.repeat(np.arange(4), 16)
    frame = np.tile(np.arange(16), 4)
    names4 = np.array(["empty_hand", "ball", "cup", "pen"], dtype=object)
    changes = {
        "all recordings in the training split": {"splitId": np.zeros(64)},
        "all recordings in the test split": {"splitId": np.ones(64)},
        "no balanced frame": {"isBalanced": np.zeros(64, bool)},
        "no valid frame": {"hasValidLabel": np.zeros(64, bool)},
        "test recordings without a balanced frame": {"isBalanced": rec % 2 == 0},
        "a class missing from test": {"splitId": (rec == 1).astype(float)},
        "a class missing from training": {"splitId": (rec != 0).astype(float)},
        "named classes without frames": {"objects": names4},
        "one object only": {"objectId": np.zeros(64)},
        "no balanced validation frame": {"isBalanced": frame < 14},
        "a class of one balanced frame (random_712)": {"isBalanced": (rec < 2) | ((rec == 2) & (frame == 0))},
    }
    for change in changes.values():
        yield _good_stag() | change
    yield _stag(8)  # 2 frames a recording: no validation tail at all


def _degenerate_materials():
    """Well-formed material sets whose classes cannot carry the n-shot protocol's splits."""
    for n_classes, per in ((6, 8), (7, 8), (8, 2), (8, 3)):  # too few classes; too few for smoke's n = 3
        yield _materials(n_classes, per)
    one = _materials(8, 4)
    one["y"] = np.zeros_like(one["y"])  # every sample of the first class
    yield one
    empty = _materials(8, 4)
    empty["classes"] = np.array([f"m{i}" for i in range(9)])  # a named class with no samples
    yield empty


def _degenerate_cases():
    for i, fields in enumerate(_degenerate_stag()):
        yield "mat-degenerate", "set.mat", _mat_bytes(fields, do_compression=bool(i % 2)), (glove_protocol,)
    for i, arrays in enumerate(_degenerate_materials()):
        yield "npz-degenerate", "set.npz", _npz_bytes(**arrays), (nshot_protocol,)
        yield "mat-degenerate", "set.mat", _mat_bytes(arrays, do_compression=bool(i % 2)), (nshot_protocol,)


def _all_cases(tmp: Path):
    rng = random.Random(SEED)
    for kind, name, data in _npz_cases(rng, tmp):
        yield kind, name, data, (load_materials,)
    for kind, name, data in _mat_cases(rng, tmp):
        yield kind, name, data, (load_materials, load_stag)
    for kind, name, data in _text_cases(rng):
        yield kind, name, data, (user.load,)
    yield from _degenerate_cases()


def _run(load, path: Path) -> tuple[str, float, int]:
    tracemalloc.start()
    start = time.perf_counter()
    try:
        load(path)
        outcome = "loaded"
    except InputError as e:
        assert "\n" not in str(e), str(e)
        outcome = "refused"
    finally:
        seconds = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return outcome, seconds, peak


def test_fuzzed_inputs_end_in_an_input_error_in_bounded_time_and_memory(tmp_path):
    tally: Counter = Counter()
    for n, (kind, name, data, loaders) in enumerate(_all_cases(tmp_path)):
        path = tmp_path / f"{n}-{name}"
        path.write_bytes(data)
        for load in loaders:
            try:
                outcome, seconds, peak = _run(load, path)
            except Exception as e:  # anything but an InputError is a failure: report which case
                pytest.fail(f"case {n} ({kind}) through {load.__name__}: {type(e).__name__}: {str(e)[:200]}")
            assert seconds < MAX_SECONDS, f"case {n} ({kind}) through {load.__name__}: {seconds:.1f} s"
            assert peak < MAX_BYTES, f"case {n} ({kind}) through {load.__name__}: {peak >> 20} MB"
            # Only a random byte change may leave a loadable file.
            assert outcome == "refused" or kind.endswith(("-mutated", "-structure")), f"case {n} ({kind}) loaded"
            tally[outcome] += 1
        path.unlink()
    print(f"fuzz: {sum(tally.values())} loads of {n + 1} files: {dict(tally)}")
    assert tally["refused"] > 0.9 * sum(tally.values())


def test_the_undamaged_seeds_of_the_degenerate_cases_pass_the_protocols(tmp_path):
    """The degenerate files are refused for their one change, not for their base."""
    (tmp_path / "good.mat").write_bytes(_mat_bytes(_good_stag()))
    glove_protocol(tmp_path / "good.mat")
    (tmp_path / "good.npz").write_bytes(_npz_bytes(**_materials(8, 4)))
    nshot_protocol(tmp_path / "good.npz")
