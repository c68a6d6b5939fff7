"""Small files that declare big arrays: ``.npz`` members and MATLAB v5 variables written by hand.

A member's header declares any shape; its data is ``fill`` bytes of zeros, compressed as
they stream out, so a file of a few hundred kB can hold hundreds of MB (a "bomb"), or
declare terabytes and hold nothing.
"""

from __future__ import annotations

import io
import math
import struct
import time
import tracemalloc
import zipfile
import zlib
from pathlib import Path

import numpy as np
import scipy.io

from tactile_tune.errors import InputError

_CHUNK = 1 << 22


def _zeros(n: int):
    while n > 0:
        yield bytes(min(n, _CHUNK))
        n -= _CHUNK


def npz(path: Path, members: dict[str, tuple[tuple[int, ...], str, int | None]]) -> Path:
    """``{name: (shape, dtype, fill)}``: a deflated ``.npz`` member per name, ``fill`` bytes of zero
    data (None: as many as the shape needs)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        for name, (shape, dtype, fill) in members.items():
            dt = np.dtype(dtype)
            with z.open(f"{name}.npy", "w", force_zip64=True) as fh:
                header = {"descr": np.lib.format.dtype_to_descr(dt), "fortran_order": False, "shape": shape}
                np.lib.format.write_array_header_1_0(fh, header)
                for chunk in _zeros(math.prod(shape) * dt.itemsize if fill is None else fill):
                    fh.write(chunk)
    return path


def _pad8(b: bytes) -> bytes:
    return b + bytes(-len(b) % 8)


def _mat_double(name: str, shape: tuple[int, ...], fill: int | None) -> bytes:
    """One compressed MATLAB v5 variable: a double array of ``shape`` holding ``fill`` zero bytes."""
    declared = math.prod(shape) * 8
    fill = declared if fill is None else fill
    head = (
        struct.pack("<IIII", 6, 8, 6, 0)  # array flags: miUINT32, class mxDOUBLE
        + struct.pack("<II", 5, 4 * len(shape))
        + _pad8(struct.pack(f"<{len(shape)}i", *shape))
        + struct.pack("<II", 1, len(name))
        + _pad8(name.encode())
        + struct.pack("<II", 9, min(declared, 2**32 - 1))
    )  # miDOUBLE, then the data
    body_len = len(head) + fill + (-fill % 8)
    comp = zlib.compressobj(1)
    out = [comp.compress(struct.pack("<II", 14, min(body_len, 2**32 - 1)) + head)]  # miMATRIX
    out += [comp.compress(chunk) for chunk in _zeros(fill + (-fill % 8))]
    out.append(comp.flush())
    data = b"".join(out)
    return struct.pack("<II", 15, len(data)) + data  # miCOMPRESSED


def mat(path: Path, small: dict, big: dict[str, tuple[tuple[int, ...], int | None]]) -> Path:
    """A v5 ``.mat``: the ``small`` variables as ``scipy.io.savemat`` writes them, then each of
    ``big`` (``{name: (shape, fill)}``) as a compressed double array of zeros."""
    buf = io.BytesIO()
    scipy.io.savemat(buf, small, do_compression=True)
    path.write_bytes(buf.getvalue() + b"".join(_mat_double(n, s, f) for n, (s, f) in big.items()))
    return path


def measure(load, path):
    """``load(path)``'s result (or the exception it raised), the peak of memory it allocated
    (tracemalloc counts numpy's buffers too) and the seconds it took."""
    tracemalloc.start()
    start = time.perf_counter()
    try:
        result = load(path)
    except Exception as e:  # noqa: BLE001 - the caller checks which
        result = e
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return result, peak, time.perf_counter() - start


def refusal(load, path) -> tuple[str, int, float]:
    """``measure`` of a load that must end in an InputError: its message, peak bytes, seconds."""
    result, peak, seconds = measure(load, path)
    if not isinstance(result, InputError):
        raise AssertionError(f"{path.name}: expected an InputError, got {result!r}") from (
            result if isinstance(result, Exception) else None
        )
    return str(result), peak, seconds
