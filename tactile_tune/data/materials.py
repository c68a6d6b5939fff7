"""The tactile material set of Tulbure & Bäuml (2018): its format and its loader.

The n-shot paper (Bäuml & Tulbure, seed 001) uses 36 household materials with
100 samples each; a sample is 1.33 s of a 4x4-taxel skin at 750 Hz, i.e. an
array of shape (1000, 4, 4), recorded while a robot finger slides over the
material at about 3 cm/s with about 1 N.

No public file format is known, so (``docs/data_materials.md``, **choice**) the
loader reads ``.npz`` (``np.load(allow_pickle=False)``) or ``.mat``
(``scipy.io.loadmat``) files holding ``X`` (N, T, 4, 4), ``y`` (N,) and
``classes`` (K,).  The synthetic stand-in is ``data/materials_synth.py``.
"""

from __future__ import annotations

import hashlib
import lzma
import math
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tactile_tune.data import declared
from tactile_tune.errors import InputError

SAMPLE_RATE_HZ = 750.0
SAMPLE_LENGTH = 1000
GRID = (4, 4)
MIN_LENGTH = 32  # the shortest sample a file may hold
# The n-shot protocol partitions a set by class (docs/protocol_nshot.md): each split draws its
# task classes and trains TactNet-II on the rest, its knowledge classes.  There must be at least
# two of those: a classifier of one class learns nothing, and the Siamese twin, which pairs
# samples of different classes, fails in its first batch with one.
MIN_KNOWLEDGE_CLASSES = 2


@dataclass(frozen=True, eq=False)
class MaterialDataset:
    """A material set in memory.

    Attributes:
        X: samples of shape (N, T, 4, 4), float32 (T = 1000 for the real set).
        y: labels of shape (N,), int64, in ``0 .. K-1``.
        classes: the K material names; ``classes[y[i]]`` names sample i.
        source: ``"synthetic"`` or the base name of the file read.
        fingerprint: a content hash of X, y and classes (16 hex digits).
    """

    X: np.ndarray
    y: np.ndarray
    classes: tuple[str, ...]
    source: str
    fingerprint: str

    @property
    def n_classes(self) -> int:
        return len(self.classes)


# --------------------------------------------------------------------------- loading


def load_materials(path) -> MaterialDataset:
    """Read and validate a material set from ``.npz`` or ``.mat``.

    Raises :class:`InputError` with a one-line message for a missing file, an
    unreadable (truncated, corrupt) file, one that needs pickle, a missing key,
    a bad shape or dtype, bad labels, or a class with fewer than 2 samples.
    """
    path = Path(path)
    return validate(_reader(path)(path, load=True), source=path.name, where=path.name)


def declared_samples(path) -> int:
    """N, the number of samples a materials file declares, from its headers alone.

    Checked as :func:`load_materials` checks the headers (nothing is loaded), so a sweep
    can refuse its --shots, or a bad file, before it starts anything."""
    path = Path(path)
    return _reader(path)(path, load=False)["X"].shape[0]


def _reader(path: Path):
    if not path.exists():
        raise InputError(f"materials file not found: {path}")
    if not path.is_file():
        raise InputError(f"materials path is not a file: {path}")
    suffix = path.suffix.lower()
    if suffix not in (".npz", ".mat"):
        raise InputError(f"materials file {path.name}: unsupported suffix {suffix!r}; use .npz or .mat")
    return read_npz if suffix == ".npz" else _read_mat


FIELDS = ("X", "y", "classes")
# What a broken .npz makes zipfile, zlib and numpy's header reader raise.
_NPZ_ERRORS = (
    OSError,
    EOFError,
    ValueError,
    KeyError,
    zipfile.BadZipFile,
    zlib.error,
    lzma.LZMAError,
    NotImplementedError,
    RuntimeError,
)


def read_npz(path: Path, load: bool = True) -> dict:
    """The arrays X, y, classes; or with ``load=False`` their declared fields, checked."""
    try:
        fields, found = declared.npz_fields(path, FIELDS)
        if any(f.kind == "O" for f in fields.values()):
            raise InputError(
                f"materials file {path.name}: holds object arrays that need pickle; "
                "save X, y, classes as plain numeric/str arrays"
            )
        _check_declared(fields, found, path.name)
        if not load:
            return fields
        with np.load(path, allow_pickle=False) as f:
            return {k: f[k] for k in FIELDS}
    except InputError:
        raise
    except ValueError as e:
        if "pickle" in str(e).lower():
            raise InputError(
                f"materials file {path.name}: holds object arrays that need pickle; "
                "save X, y, classes as plain numeric/str arrays"
            ) from None
        raise InputError(f"materials file {path.name}: not a readable .npz ({_one_line(e)})") from None
    except _NPZ_ERRORS as e:
        raise InputError(f"materials file {path.name}: truncated or corrupt .npz ({type(e).__name__})") from None


def _read_mat(path: Path, load: bool = True) -> dict:
    """The arrays X, y, classes; or with ``load=False`` their declared fields, checked."""
    try:
        fields = declared.mat_fields(path)
        _check_declared({k: f for k, f in fields.items() if k in FIELDS}, list(fields), path.name)
        if not load:
            return fields
        import scipy.io  # here, not at the top: a plan reads this module's names without it

        mat = scipy.io.loadmat(path, squeeze_me=False, variable_names=FIELDS)
    except NotImplementedError:
        raise InputError(f"materials file {path.name}: MATLAB v7.3 (HDF5) is not supported; save with -v7") from None
    except InputError:
        raise
    except Exception as e:  # scipy raises many types (ValueError, TypeError, OSError) for bad files
        raise InputError(f"materials file {path.name}: truncated or corrupt .mat ({type(e).__name__})") from None
    return {"X": mat["X"], "y": np.ravel(mat["y"]), "classes": _mat_strings(mat["classes"], path.name)}


def _check_declared(fields: dict[str, declared.Field], found: list[str], where: str) -> None:
    """Refuse, from the headers alone, missing fields, a layout that is not a material set, or one
    too big to load: a small compressed file can declare an X of terabytes."""
    missing = [k for k in FIELDS if k not in fields]
    if missing:
        raise InputError(
            f"materials file {where}: missing key(s) {', '.join(missing)}; found {', '.join(found) or 'none'}"
        )
    x, y = fields["X"].shape, fields["y"].shape
    if len(x) != 4 or x[2:] != GRID or x[1] < MIN_LENGTH:
        raise InputError(_x_shape_error(where, x))
    if math.prod(y) != x[0] or sum(d != 1 for d in y) > 1:
        raise InputError(f"materials file {where}: y must have shape ({x[0]},), got {y}")
    big = declared.too_big(fields)
    if big is not None:
        raise InputError(
            f"materials file {where}: {big!r} declares shape {fields[big].shape} "
            f"({declared.size_text(fields[big].nbytes)}); a material set may hold at most "
            f"{declared.size_text(declared.MAX_DECLARED_BYTES)}"
        )


def _x_shape_error(where: str, shape: tuple) -> str:
    return f"materials file {where}: X must have shape (N, T, 4, 4) with T >= {MIN_LENGTH}, got {shape}"


def _one_line(e: Exception) -> str:
    return " ".join(str(e).split())[:200]


def _mat_strings(a: np.ndarray, where: str) -> np.ndarray:
    """Class names from a MATLAB char matrix or cell array, as a (K,) str array."""
    if a.dtype.kind in "US":
        # A char matrix loads as (K,) or (1, K) strings padded with spaces.
        return np.array([str(s).strip() for s in np.ravel(a)])
    if a.dtype == object:
        out = []
        for cell in np.ravel(a):
            cell = np.asarray(cell)
            if cell.dtype.kind not in "US" or cell.size != 1:
                raise InputError(f"materials file {where}: 'classes' must hold strings")
            out.append(str(cell.ravel()[0]).strip())
        return np.array(out)
    raise InputError(f"materials file {where}: 'classes' must hold strings, got dtype {a.dtype}")


def validate(raw: dict[str, np.ndarray], source: str, where: str) -> MaterialDataset:
    X, y, classes = raw["X"], np.asarray(raw["y"]), np.asarray(raw["classes"])
    if X.dtype.kind not in "iuf":
        raise InputError(f"materials file {where}: X must be numeric, got dtype {X.dtype}")
    if X.ndim != 4 or X.shape[2:] != GRID or X.shape[1] < MIN_LENGTH:
        raise InputError(_x_shape_error(where, X.shape))
    X = np.ascontiguousarray(X, dtype=np.float32)
    if not np.isfinite(X).all():
        raise InputError(f"materials file {where}: X holds NaN or infinite values")
    if y.ndim != 1 or y.shape[0] != X.shape[0]:
        raise InputError(f"materials file {where}: y must have shape ({X.shape[0]},), got {y.shape}")
    if y.dtype.kind == "f":
        if not np.all(np.isfinite(y)) or not np.all(y == np.round(y)):
            raise InputError(f"materials file {where}: y must hold integer labels")
    elif y.dtype.kind not in "iu":
        raise InputError(f"materials file {where}: y must hold integer labels, got dtype {y.dtype}")
    y = y.astype(np.int64)
    if classes.ndim != 1 or classes.dtype.kind not in "US":
        raise InputError(
            f"materials file {where}: classes must be a (K,) string array, got {classes.dtype} {classes.shape}"
        )
    names = tuple(str(c) for c in classes)
    k = len(names)
    if k < 2:
        raise InputError(f"materials file {where}: need at least 2 classes, got {k}")
    if len(set(names)) != k:
        raise InputError(f"materials file {where}: class names are not unique")
    if y.size and (y.min() < 0 or y.max() >= k):
        raise InputError(f"materials file {where}: labels must lie in 0..{k - 1}, got {y.min()}..{y.max()}")
    counts = np.bincount(y, minlength=k)
    if counts.min() < 2:
        bad = names[int(np.argmin(counts))]
        raise InputError(f"materials file {where}: class {bad!r} has {counts.min()} sample(s), need at least 2")
    return MaterialDataset(X=X, y=y, classes=names, source=source, fingerprint=fingerprint(X, y, names))


def fingerprint(X: np.ndarray, y: np.ndarray, classes: tuple[str, ...]) -> str:
    h = hashlib.blake2b(digest_size=8)
    h.update(repr((X.shape, y.shape)).encode())
    h.update(np.ascontiguousarray(X).tobytes())
    h.update(np.ascontiguousarray(y).tobytes())
    h.update("\0".join(classes).encode())
    return h.hexdigest()
