"""The MIT STAG tactile-glove set: loader of ``metadata.mat`` and its splits.

The file format is described in ``docs/data_glove.md`` and ``docs/protocol_glove.md``.
:func:`load_stag` reads a real file or a synthetic one written by
:mod:`tactile_tune.data.glove_synth`; both have the same fields.

Example::

    ds = load_stag("metadata.mat")
    part = partition(ds, "by_recording")
    anchors = np.flatnonzero(ds.balanced & (part == TRAIN))
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tactile_tune.data import declared
from tactile_tune.errors import InputError

# Pressure -> [0, 1]: clip((p - low) / (high - low), 0, 1).  "stag" is the reference code's
# (the default); "paper" is the glove paper's text, which maps 500..1024 to 0..1.
NORMALIZATIONS = {"stag": (500.0, 650.0), "paper": (500.0, 1024.0)}
P_LOW, P_HIGH = NORMALIZATIONS["stag"]
MAP_SHAPE = (32, 32)

TRAIN, VAL, TEST = 0, 1, 2
SPLITS = ("by_recording", "random_712", "holdout_recording")
# The paper's random split: at most this many balanced frames per class.
RANDOM_712_PER_CLASS = 2000

_VECTOR_FIELDS = ("objectId", "recordingId", "splitId", "hasValidLabel", "isBalanced", "frame")
_NAME_FIELDS = ("objects", "recordings", "splits")
_FIELDS = ("pressure",) + _VECTOR_FIELDS + _NAME_FIELDS


@dataclass(frozen=True, eq=False)  # eq=False: compared and hashed by identity, arrays have no truth value
class GloveDataset:
    """All frames of one glove file, normalised, with their labels.

    Attributes:
        x: (F, 32, 32) float32, ``clip((p - low) / (high - low), 0, 1)`` with ``(low, high)``
            from :data:`NORMALIZATIONS`; cells outside ``mask`` are 0.
        y: (F,) int64 object id, 0 is ``empty_hand``.
        recording: (F,) int64 recording id.
        split: (F,) int8 from the file: 0 train, 1 test.
        valid: (F,) bool, ``hasValidLabel``.
        balanced: (F,) bool, ``isBalanced`` (always a subset of ``valid``).
        frame: (F,) int64 frame index within its recording.
        classes: the object names, index = object id.
        mask: (32, 32) bool, the active sensor cells (those whose value varies over the file).
        source: "synthetic" or the file's base name.
        fingerprint: short sha1 hex of the file content, for cache keys.
        normalization: the key of :data:`NORMALIZATIONS` that made ``x``.
    """

    x: np.ndarray
    y: np.ndarray
    recording: np.ndarray
    split: np.ndarray
    valid: np.ndarray
    balanced: np.ndarray
    frame: np.ndarray
    classes: tuple[str, ...]
    mask: np.ndarray
    source: str
    fingerprint: str
    normalization: str = "stag"

    @property
    def n_classes(self) -> int:
        return len(self.classes)


def load_stag(path: str | Path, source: str | None = None, normalization: str = "stag") -> GloveDataset:
    """Load a STAG ``metadata.mat`` (real or synthetic) and validate it.

    Args:
        path: the ``.mat`` file.
        source: the name recorded in ``GloveDataset.source``; default the file's base name.
        normalization: a key of :data:`NORMALIZATIONS`.

    Raises:
        InputError: the file is missing, unreadable, lacks a field, or has bad shapes or ids.
    """
    path = Path(path)
    if normalization not in NORMALIZATIONS:
        raise InputError(f"unknown normalization {normalization!r}; known: {', '.join(NORMALIZATIONS)}")
    if not path.is_file():
        raise InputError(f"data file {path} does not exist")
    try:
        _check_declared(declared.mat_fields(path), path)
        # Only the fields used: the real file holds more (batchId, ts, ...), left unread.
        import scipy.io  # here, not at the top: a plan reads this module's names without it

        mat = scipy.io.loadmat(path, struct_as_record=False, squeeze_me=True, variable_names=_FIELDS)
    except InputError:
        raise
    except Exception as exc:  # scipy raises many types for corrupt files; all mean "unreadable"
        detail = " ".join(str(exc).split())[:200]  # one line, whatever scipy wrote
        raise InputError(f"data file {path} is not a readable .mat file ({type(exc).__name__}: {detail})") from exc

    pressure = _pressure(mat["pressure"], path)
    n = len(pressure)
    vec = {name: _vector(mat[name], name, n, path) for name in _VECTOR_FIELDS}
    names = {name: _names(mat[name], name, path) for name in _NAME_FIELDS}

    for ids, table in (("objectId", "objects"), ("recordingId", "recordings"), ("splitId", "splits")):
        v = vec[ids]
        if v.min() < 0 or v.max() >= len(names[table]):
            raise InputError(f"data file {path} has {ids} outside 0..{len(names[table]) - 1} (the size of '{table}')")
    split = _split_codes(vec["splitId"], names["splits"], path)
    recording = vec["recordingId"]
    _check_one_split_per_recording(recording, split, path)

    # A cell is a sensor iff its reading ever changes; padding is constant (510 in the real file).
    mask = pressure.min(0) != pressure.max(0)
    low, high = NORMALIZATIONS[normalization]
    x = pressure.astype(np.float32)  # in place from here: the real file is 135k frames
    x -= low
    x /= high - low
    np.clip(x, 0.0, 1.0, out=x)
    x *= mask
    valid = vec["hasValidLabel"].astype(bool)
    return GloveDataset(
        x=x,
        y=vec["objectId"],
        recording=recording,
        split=split,
        valid=valid,
        balanced=vec["isBalanced"].astype(bool) & valid,  # the format promises balanced implies valid
        frame=vec["frame"],
        classes=names["objects"],
        mask=mask,
        source=source if source is not None else path.name,
        fingerprint=_fingerprint(path),
        normalization=normalization,
    )


def partition(ds: GloveDataset, kind: str = "by_recording", seed: int = 0, val_fraction: float = 0.125) -> np.ndarray:
    """Assign every frame to TRAIN, VAL or TEST (or -1: not usable).

    ``by_recording`` (default, as STAG): frames of test recordings (``split == 1``) are TEST.
    Of each train recording, the last ``val_fraction`` of its valid frames by frame index
    (a contiguous tail) are VAL and the rest TRAIN, so val frames neighbour train frames at
    one boundary only. Deterministic; ``seed`` is unused.

    ``holdout_recording``: TEST as ``by_recording``; of each object's training recordings the
    last (highest recording id) is VAL, whole, and the others are TRAIN, so validation, like
    test, is a session the network never saw.  Each object needs two training recordings
    (STAG's file has two per object; ``docs/protocol_glove.md``).  Deterministic.

    ``random_712`` (the paper's split): per class, at most 2000 balanced frames are shuffled
    with ``seed`` and cut 7:1:2 into TRAIN/VAL/TEST; balanced frames over the cap get -1; every
    other valid frame is drawn TRAIN/VAL/TEST with probabilities 0.7/0.1/0.2. This split leaks:
    consecutive frames of one recording are near-duplicates, and they land in both train and test.

    Consumers take anchors as ``ds.balanced & (part == k)`` and the other input frames from
    ``ds.valid & (part == k)`` frames of the same recording.

    Returns:
        (F,) int8: -1 for frames that are not valid, else TRAIN, VAL or TEST.

    Raises:
        InputError: unknown ``kind`` or ``val_fraction`` outside [0, 1); or a partition the
            protocol needs is empty or lacks a class (:func:`check_partitions`).
    """
    if kind not in SPLITS:
        raise InputError(f"unknown split kind '{kind}' (choose from {', '.join(SPLITS)})")
    if not 0.0 <= val_fraction < 1.0:
        raise InputError(f"val_fraction must be in [0, 1), got {val_fraction}")
    if kind == "holdout_recording":
        part = _holdout_recording(ds)
    else:
        part = _by_recording(ds, val_fraction) if kind == "by_recording" else _random_712(ds, seed)
    check_partitions(ds, part, kind, needs_val=val_fraction > 0 or kind != "by_recording")
    return part


def check_partitions(ds: GloveDataset, part: np.ndarray, kind: str, needs_val: bool = True) -> None:
    """Refuse a file whose partitions cannot carry the glove protocol, before any trial starts.

    Anchors are balanced frames (``docs/protocol_glove.md``), so a trial trains on the
    balanced TRAIN frames, picks its best epoch or configuration on VAL and scores TEST:
    TRAIN and TEST must hold balanced frames of every class (a class never trained on cannot
    be recognised, one never scored is not measured), VAL must hold some.  Without this a file
    whose recordings are all in the training split loads, and every trial fails in scoring.

    Raises:
        InputError: one line naming the file, the split and the partition or class.
    """
    where = f"data file {ds.source}: split {kind}"
    anchors = ds.balanced & (part >= 0)
    for name, which in (("training", TRAIN), ("test", TEST)):
        present = np.bincount(ds.y[anchors & (part == which)], minlength=ds.n_classes) > 0
        if not present.any():
            hint = ""
            if which == TEST and kind == "by_recording":
                has_test = (ds.split == 1).any()
                hint = " (its test recordings hold none)" if has_test else " (no recording has splitId 'test')"
            raise InputError(f"{where} leaves the {name} partition without a balanced frame{hint}")
        if not present.all():
            missing = [ds.classes[c] for c in np.flatnonzero(~present)]
            more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
            raise InputError(
                f"{where} leaves class {missing[0]!r}{more} without a balanced {name} frame; "
                f"the glove protocol trains on and scores every class"
            )
    if needs_val and not (anchors & (part == VAL)).any():
        raise InputError(
            f"{where} leaves the validation partition without a balanced frame "
            f"(it takes the last part of each training recording's valid frames)"
            if kind == "by_recording"
            else f"{where} leaves the validation partition without a balanced frame"
        )


def _by_recording(ds: GloveDataset, val_fraction: float) -> np.ndarray:
    part = np.full(len(ds.y), -1, np.int8)
    part[ds.valid & (ds.split == 1)] = TEST
    idx = np.flatnonzero(ds.valid & (ds.split == 0))
    idx = idx[np.lexsort((ds.frame[idx], ds.recording[idx]))]  # by recording, then frame
    rec = ds.recording[idx]
    _, start, count = np.unique(rec, return_index=True, return_counts=True)
    rank = np.arange(len(idx)) - np.repeat(start, count)
    n_val = np.floor(val_fraction * count + 0.5).astype(np.int64)
    is_val = rank >= np.repeat(count - n_val, count)
    part[idx] = np.where(is_val, VAL, TRAIN)
    return part


def _holdout_recording(ds: GloveDataset) -> np.ndarray:
    part = np.full(len(ds.y), -1, np.int8)
    part[ds.valid & (ds.split == 1)] = TEST
    train = ds.valid & (ds.split == 0)
    for c in range(ds.n_classes):
        mine = train & (ds.y == c)
        recs = np.unique(ds.recording[mine])
        if len(recs) < 2:
            raise InputError(
                f"data file {ds.source}: split holdout_recording needs two training recordings of "
                f"every object, and {ds.classes[c]!r} has {len(recs)}"
            )
        part[mine] = np.where(ds.recording[mine] == recs[-1], VAL, TRAIN)
    return part


def _random_712(ds: GloveDataset, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    part = np.full(len(ds.y), -1, np.int8)
    other = np.flatnonzero(ds.valid & ~ds.balanced)
    part[other] = rng.choice(np.array([TRAIN, VAL, TEST], np.int8), size=len(other), p=[0.7, 0.1, 0.2])
    for c in range(ds.n_classes):
        idx = rng.permutation(np.flatnonzero(ds.balanced & (ds.y == c)))[:RANDOM_712_PER_CLASS]
        n_train, n_val = round(0.7 * len(idx)), round(0.1 * len(idx))
        part[idx[:n_train]] = TRAIN
        part[idx[n_train : n_train + n_val]] = VAL
        part[idx[n_train + n_val :]] = TEST
    return part


def _check_declared(fields: dict[str, declared.Field], path: Path) -> None:
    """Refuse, from the headers alone, a missing field, a layout that is not STAG's, or a file too
    big to load: a small compressed file can declare a 'pressure' of terabytes."""
    for name in _FIELDS:
        if name not in fields:
            raise InputError(f"data file {path} is missing field '{name}'")
    shape = fields["pressure"].shape
    if len(shape) not in (2, 3) or shape[-2:] != MAP_SHAPE:
        raise InputError(
            f"data file {path} has 'pressure' of shape {shape} and type "
            f"{fields['pressure'].kind}, expected (F, 32, 32) numbers"
        )
    n = math.prod(shape[:-2])
    for name in _VECTOR_FIELDS:
        vec = fields[name].shape
        if math.prod(vec) != n or sum(d != 1 for d in vec) > 1:
            raise InputError(f"data file {path} has '{name}' of shape {vec}, expected ({n},) like 'pressure'")
    big = declared.too_big({k: fields[k] for k in _FIELDS})
    if big is not None:
        raise InputError(
            f"data file {path} has {big!r} of declared shape {fields[big].shape} "
            f"({declared.size_text(fields[big].nbytes)}); a glove data file may hold at most "
            f"{declared.size_text(declared.MAX_DECLARED_BYTES)}"
        )


def _pressure(value: object, path: Path) -> np.ndarray:
    arr = np.asarray(value)
    if arr.shape == MAP_SHAPE:  # squeeze_me turns a one-frame file into a single map
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[1:] != MAP_SHAPE or not np.issubdtype(arr.dtype, np.number):
        raise InputError(
            f"data file {path} has 'pressure' of shape {arr.shape} and type {arr.dtype}, expected (F, 32, 32) numbers"
        )
    if len(arr) == 0:
        raise InputError(f"data file {path} has no frames")
    if np.issubdtype(arr.dtype, np.inexact) and not np.all(np.isfinite(arr)):
        raise InputError(f"data file {path} has NaN or infinite values in 'pressure'")
    return arr


def _vector(value: object, name: str, n: int, path: Path) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(value))
    if arr.ndim != 1 or len(arr) != n:
        raise InputError(f"data file {path} has '{name}' of shape {arr.shape}, expected ({n},) like 'pressure'")
    if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise InputError(f"data file {path} has non-numeric '{name}' (type {arr.dtype})")
    if np.issubdtype(arr.dtype, np.floating) and not np.all(np.isfinite(arr) & (arr == np.round(arr))):
        raise InputError(f"data file {path} has non-integer values in '{name}'")
    return arr.astype(np.int64)  # MATLAB files often store ids as double


def _names(value: object, name: str, path: Path) -> tuple[str, ...]:
    if isinstance(value, str):  # squeeze_me turns a one-entry cell array into a str
        return (value,)
    arr = np.atleast_1d(np.asarray(value, dtype=object))
    if arr.ndim != 1 or not all(isinstance(v, str) for v in arr):
        raise InputError(f"data file {path} has '{name}' that is not a list of names")
    return tuple(str(v).strip() for v in arr)  # char matrices pad names with spaces


def _split_codes(split_id: np.ndarray, split_names: tuple[str, ...], path: Path) -> np.ndarray:
    # Map through the names so that a file listing ['test', 'train'] still means what it says.
    code = {"train": 0, "test": 1}
    lower = [s.lower() for s in split_names]
    if any(s not in code for s in lower):
        raise InputError(f"data file {path} has 'splits' {list(split_names)}, expected names 'train' and 'test'")
    return np.array([code[s] for s in lower], np.int8)[split_id]


def _check_one_split_per_recording(recording: np.ndarray, split: np.ndarray, path: Path) -> None:
    # The by-recording split relies on this; a violation would leak test frames into training.
    pairs = np.unique(np.stack([recording, split.astype(np.int64)]), axis=1)
    recs, counts = np.unique(pairs[0], return_counts=True)
    if np.any(counts > 1):
        raise InputError(f"data file {path} has recording {recs[counts > 1][0]} in both train and test splits")


def _fingerprint(path: Path) -> str:
    h = hashlib.sha1()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 22), b""):
            h.update(chunk)
    return h.hexdigest()[:12]
