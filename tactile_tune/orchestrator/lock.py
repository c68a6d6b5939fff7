"""One live run per sweep: a lock held for as long as a sweep runs.

Two runs of one sweep name would both pass the "already exists" check and then write
one Ray Tune state folder and one MLflow parent run together.  So a run takes an
exclusive ``flock`` on a file named after the sweep's state folder, and holds it until
it ends.  The kernel releases a ``flock`` when its process dies, however it dies: a
lock file left by a killed run is not held, so it is stale by construction and the
next run takes it over without asking.  No pid check is needed, and a reused pid
cannot fool it.

The lock is keyed on the state folder resolved (links followed, ``file://`` read as
the path it names), so ``--storage file:///abs/r`` and ``--storage /abs/r`` take one
lock.  The lock files live in one fixed folder per user, ``/tmp/tactile-tune-<uid>``:
not ``$TMPDIR``, which differs between shells, jobs and schedulers, and not the user's
folders, so a refused command leaves nothing there.  ``/tmp`` is shared, so that folder
is trusted only as a real folder (not a link) owned by this user with mode 0700, and
the lock file is opened without following a link: a planted one cannot make a run
write its lock into a file of the user's.  The locks order runs of one user on one
machine: two machines sharing a storage URI do not see each other's locks.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import stat
import time
from pathlib import Path
from urllib.parse import unquote, urlparse

from tactile_tune.errors import InputError
from tactile_tune.files import reason

# The folder of the lock files; None: /tmp/tactile-tune-<uid> (tests point it elsewhere).
ROOT: Path | None = None


def lock_root() -> Path:
    return ROOT if ROOT is not None else Path("/tmp") / f"tactile-tune-{os.geteuid()}"


def state_key(state_folder: str) -> str:
    """The state folder as one string however it was given: a path or ``file://`` URI
    resolved, another URI with its scheme in lower case and no trailing slash."""
    if "://" in state_folder:
        scheme, rest = state_folder.split("://", 1)
        if scheme.lower() != "file":
            return f"{scheme.lower()}://{rest.rstrip('/')}"
        state_folder = unquote(urlparse(state_folder).path)
    return os.path.realpath(state_folder)


def lock_path(state_folder: str) -> Path:
    """The lock file of a sweep's state folder (a path or a storage URI)."""
    digest = hashlib.sha1(state_key(state_folder).encode()).hexdigest()[:16]
    return lock_root() / f"{digest}.lock"


@contextlib.contextmanager
def sweep_lock(state_folder: str, name: str):
    """Hold the lock of ``state_folder`` for the block; InputError if a live run holds it,
    or if the lock folder or file is not safely this user's."""
    path = lock_path(state_folder)
    _own_folder(path.parent)
    fd = _acquire(path, name)
    try:
        os.ftruncate(fd, 0)
        os.write(
            fd,
            json.dumps(
                {"sweep": name, "pid": os.getpid(), "since": time.time(), "state": state_key(state_folder)}
            ).encode(),
        )
        yield
    finally:
        # Unlink while holding it: a run waiting to open this file then finds it gone
        # (or replaced) and starts over on a fresh one, see _acquire.
        path.unlink(missing_ok=True)
        os.close(fd)


def _own_folder(root: Path) -> None:
    """Create the lock folder (mode 0700), or check that the one there is this user's alone."""
    try:
        os.mkdir(root, 0o700)
    except FileExistsError:
        pass
    except OSError as e:
        raise InputError(f"cannot create the lock folder {root}: {reason(e)}") from None
    st = os.lstat(root)
    me = os.geteuid()
    if stat.S_ISLNK(st.st_mode):
        problem = "is a symbolic link"
    elif not stat.S_ISDIR(st.st_mode):
        problem = "is not a folder"
    elif st.st_uid != me:
        problem = f"belongs to uid {st.st_uid}"
    elif st.st_mode & 0o077:
        problem = f"has mode {stat.S_IMODE(st.st_mode):04o}"
    else:
        return
    raise InputError(
        f"the lock folder {root} {problem}; it must be a folder of this user's (uid {me}) "
        f"that no one else can use (mode 0700): remove it, then run again"
    )


def _acquire(path: Path, name: str) -> int:
    while True:
        try:  # never through a link, never a file of someone else's
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
        except OSError as e:
            what = "is a symbolic link" if e.errno == errno.ELOOP else f"cannot be opened: {reason(e)}"
            raise InputError(f"the lock file {path} {what}; remove it, then run again") from None
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_uid != os.geteuid():
            os.close(fd)
            raise InputError(f"the lock file {path} is not a file of this user's; remove it, then run again")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise InputError(
                f"a run of sweep {name!r} is already running{holder}; wait for it to end, or stop it first"
            ) from None
        try:  # the file we locked must still be the one at ``path``, not one unlinked since
            same = st.st_ino == os.stat(path, follow_symlinks=False).st_ino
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
