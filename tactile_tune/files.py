"""Writing cache files so that an interrupted or concurrent run never sees half a file."""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from tactile_tune.errors import InputError


def atomic_write(path: Path, write: Callable[[BinaryIO], object]) -> None:
    """Call ``write`` on a temporary file beside ``path``, then move it into place.

    The file is flushed to the disk before the rename, and the rename before returning:
    a crash leaves the old file or the whole new one, never an empty one under ``path``.

    Raises:
        InputError: the disk refused (full, read-only, no permission), naming ``path``;
            no temporary file is left behind.
    """
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}-", suffix=".tmp")
    except OSError as e:
        raise InputError(f"cannot write {path}: {reason(e)}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(e, OSError):
            raise InputError(f"cannot write {path}: {reason(e)}") from None
        raise
    _sync_dir(path.parent)


def make_dir(path: Path) -> Path:
    """``path`` and its parents, created where missing; InputError naming it where it cannot be."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create folder {path}: {reason(e)}") from None
    return path


def reason(e: OSError) -> str:
    """``no space left on device``: the system's words for an OSError, without the path."""
    text = os.strerror(e.errno) if e.errno and e.errno > 0 else (e.strerror or str(e))
    return text[:1].lower() + text[1:]


def _sync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable (POSIX; elsewhere the rename is all there is)."""
    if os.name != "posix":
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    except OSError:  # some file systems cannot sync a folder; the file itself is synced
        pass
    finally:
        os.close(fd)


# How a full disk shows in an error's text, where no OSError carries its errno (sqlite's, Ray's).
DISK_FULL_SIGNS = (
    "no space left on device",
    "database or disk is full",
    "disk quota exceeded",
    f"[errno {errno.ENOSPC}]",
    f"[errno {errno.EDQUOT}]",
)


def is_disk_full(error: BaseException | str | None) -> bool:
    """Whether an exception (or its chain), or a message, says the disk is full."""
    seen = 0
    while isinstance(error, BaseException) and seen < 10:
        if isinstance(error, OSError) and error.errno in (errno.ENOSPC, errno.EDQUOT):
            return True
        if any(s in str(error).lower() for s in DISK_FULL_SIGNS):
            return True
        error, seen = error.__cause__ or error.__context__, seen + 1
    return isinstance(error, str) and any(s in error.lower() for s in DISK_FULL_SIGNS)
