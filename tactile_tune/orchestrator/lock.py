"""One live run per sweep: a lock held for as long as a sweep runs.

Two runs of one sweep name would both pass the "already exists" check and then write
one Ray Tune state folder and one MLflow parent run together.  So a run takes an
exclusive ``flock`` on a file named after the sweep's state folder, and holds it until
it ends.  The kernel releases a ``flock`` when its process dies, however it dies: a
lock file left by a killed run is not held, so it is stale by construction and the
next run takes it over without asking.  No pid check is needed, and a reused pid
cannot fool it.

The lock files live in the system's temp folder (``tactile-tune-locks-<uid>``), not
in the user's folders: a refused command leaves nothing there.  They lock runs on one
machine: two machines sharing a storage URI do not see each other's locks.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import tempfile
import time
from pathlib import Path

from tactile_tune.errors import InputError


def lock_path(state_folder: str) -> Path:
    """The lock file of a sweep's state folder (a path or a storage URI)."""
    digest = hashlib.sha1(state_folder.encode()).hexdigest()[:16]
    return Path(tempfile.gettempdir()) / f"tactile-tune-locks-{os.getuid()}" / f"{digest}.lock"


@contextlib.contextmanager
def sweep_lock(state_folder: str, name: str):
    """Hold the lock of ``state_folder`` for the block; InputError if a live run holds it."""
    path = lock_path(state_folder)
    path.parent.mkdir(mode=0o700, exist_ok=True)
    fd = _acquire(path, name)
    try:
        os.ftruncate(fd, 0)
        os.write(
            fd, json.dumps({"sweep": name, "pid": os.getpid(), "since": time.time(), "state": state_folder}).encode()
        )
        yield
    finally:
        # Unlink while holding it: a run waiting to open this file then finds it gone
        # (or replaced) and starts over on a fresh one, see _acquire.
        path.unlink(missing_ok=True)
        os.close(fd)


def _acquire(path: Path, name: str) -> int:
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise InputError(
                f"a run of sweep {name!r} is already running{holder}; wait for it to end, or stop it first"
            ) from None
        try:  # the file we locked must still be the one at ``path``, not one unlinked since
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)


def _holder(fd: int) -> str:
    try:
        info = json.loads(os.pread(fd, 4096, 0) or b"{}")
        since = time.strftime("%H:%M:%S", time.localtime(info["since"]))
        return f" (pid {info['pid']}, since {since})"
    except (OSError, ValueError, KeyError, TypeError):
        return ""
