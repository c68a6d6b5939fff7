"""What a data file declares (field names, shapes, sizes), read from its headers alone.

A small compressed file can declare an array of terabytes: ``np.load`` or
``scipy.io.loadmat`` would allocate it before finding out.  The loaders read
these headers first and refuse a layout or a size that cannot be a data set, so
that nothing is decompressed or allocated past what a real file needs.
"""

from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# The real data sets are 0.5 GB (the material set in float64) and about 1.1 GB (STAG's
# 135k frames of 32x32 in float64); a declared total over this is refused unread.
MAX_DECLARED_BYTES = 4 << 30

# Bytes per element as loaded; a char becomes a 4-byte unicode code point, and a cell or
# struct element is a Python object (its contents are not declared in the file's headers).
_MAT_ITEMSIZE = {
    "double": 8,
    "single": 4,
    "int8": 1,
    "uint8": 1,
    "int16": 2,
    "uint16": 2,
    "int32": 4,
    "uint32": 4,
    "int64": 8,
    "uint64": 8,
    "logical": 1,
    "char": 4,
}
_OBJECT_BYTES = 64


@dataclass(frozen=True)
class Field:
    shape: tuple[int, ...]
    kind: str  # numpy's dtype.kind for .npz ('f', 'i', 'U', 'O', ...); MATLAB's class for .mat
    nbytes: int  # the declared size once loaded


def npz_fields(path: Path, names: tuple[str, ...]) -> tuple[dict[str, Field], list[str]]:
    """The declared fields of a ``.npz`` among ``names`` (from each member's ``.npy`` header),
    and the names of all its members.

    Raises what ``zipfile`` and ``numpy.lib.format`` raise for a file that is not one
    (``BadZipFile``, ``ValueError``, ``OSError``, ...); the caller turns it into an InputError.
    """
    out = {}
    with zipfile.ZipFile(path) as z:
        found = [info.filename.removesuffix(".npy") for info in z.infolist()]  # as np.load names them
        for info, name in zip(z.infolist(), found):
            if name in names:
                with z.open(info) as fh:
                    out[name] = _npy_field(fh)
    return out, found


def _npy_field(fh) -> Field:
    version = np.lib.format.read_magic(fh)
    if version not in ((1, 0), (2, 0), (3, 0)):
        raise ValueError(f"unknown .npy format version {version}")
    # Version 3 differs from 2 only in its header's text encoding (utf-8), never in a plain array's.
    read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
    try:
        shape, _, dtype = read(fh)  # numpy caps the header's length, so this reads at most 10 kB
    except (OSError, EOFError):
        raise
    except Exception as e:  # the header's text is parsed as a Python literal: SyntaxError, TokenError, ...
        raise ValueError(f"bad .npy header ({type(e).__name__})") from None
    _check_dims(shape)
    return Field(shape, "O" if dtype.hasobject else dtype.kind, math.prod(shape) * dtype.itemsize)


def mat_fields(path: Path) -> dict[str, Field]:
    """Every variable a ``.mat`` declares, from ``scipy.io.whosmat`` (headers only, nothing loaded)."""
    import scipy.io  # here, not at the top: a plan reads the loaders' names without it

    out = {}
    for name, shape, cls in scipy.io.whosmat(path):
        shape = tuple(int(d) for d in shape)
        _check_dims(shape)
        out[name] = Field(shape, cls, math.prod(shape) * _MAT_ITEMSIZE.get(cls, _OBJECT_BYTES))
    return out


def _check_dims(shape: tuple[int, ...]) -> None:
    if any(d < 0 for d in shape):
        raise ValueError(f"negative dimension in shape {shape}")


def too_big(fields: dict[str, Field]) -> str | None:
    """The largest field's name when the fields declare more than MAX_DECLARED_BYTES together."""
    if sum(f.nbytes for f in fields.values()) <= MAX_DECLARED_BYTES:
        return None
    return max(fields, key=lambda k: fields[k].nbytes)


def size_text(nbytes: int) -> str:
    return f"{nbytes / 2**30:.1f} GiB" if nbytes >= 2**30 else f"{nbytes / 2**20:.0f} MiB"
