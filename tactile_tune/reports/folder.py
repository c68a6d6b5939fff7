"""A report folder, read and written without ever following a symbolic link inside it.

A report goes into a folder the user names (``--out``), which may hold what others put there:
a link planted in it (``images/`` to another folder, ``report.md`` to a secret, one that
dangles to a path outside) must not make the tool write, delete or upload anything elsewhere.
So every path below the folder is opened one component at a time, relative to its parent's
descriptor and with ``O_NOFOLLOW``: a link anywhere is refused, in one line. A file is put in
place by a rename of a new file beside it, which replaces whatever has the name (a link made
after the check included) and never writes through it. The folder itself is the user's own
path and is followed, as any path the user types.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
from pathlib import Path, PurePosixPath

from tactile_tune.errors import InputError

_DIR = os.O_RDONLY | os.O_DIRECTORY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
_READ = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
_NEW = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)


class ReportFolder:
    """``out``, opened once; each method takes a path relative to it (``images/x.png``)."""

    def __init__(self, out: Path):
        self.out = out
        try:
            self.fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY | getattr(os, "O_CLOEXEC", 0))
        except NotADirectoryError:
            raise InputError(f"--out {out} exists and is not a folder") from None
        except OSError as e:
            raise InputError(f"cannot read --out {out}: {e.strerror or e}") from None

    def close(self) -> None:
        os.close(self.fd)

    def __enter__(self) -> ReportFolder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- what is there -------------------------------------------------------
    def names(self) -> list[str]:
        return os.listdir(self.fd)

    def kind(self, rel: str) -> str:
        """``missing``, ``file`` or ``other`` (a folder, say); InputError where ``rel`` or a
        folder on the way to it is a link."""
        parent = self._parent(rel, create=False)
        if parent is None:
            return "missing"
        try:
            st = os.stat(PurePosixPath(rel).name, dir_fd=parent, follow_symlinks=False)
        except FileNotFoundError:
            return "missing"
        finally:
            os.close(parent)
        if stat.S_ISLNK(st.st_mode):
            raise self._link(rel)
        return "file" if stat.S_ISREG(st.st_mode) else "other"

    def read(self, rel: str) -> bytes:
        parent = self._parent(rel, create=False)
        if parent is None:
            raise FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), str(self.out / rel))
        try:
            fd = os.open(PurePosixPath(rel).name, _READ, dir_fd=parent)
        except OSError as e:
            raise self._link(rel) if e.errno == errno.ELOOP else e from None
        finally:
            os.close(parent)
        with os.fdopen(fd, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise InputError(f"--out {self.out} holds {rel}, which is not a plain file")
            return f.read()

    # -- changes -------------------------------------------------------------
    def write(self, rel: str, data: bytes) -> None:
        """``rel`` holds ``data``: a new file beside it, synced, renamed over it."""
        parent = self._parent(rel, create=True)
        name = PurePosixPath(rel).name
        try:
            for i in range(100):
                tmp = f".{name}-{os.getpid()}-{i}.tmp"
                try:
                    fd = os.open(tmp, _NEW, 0o644, dir_fd=parent)
                    break
                except FileExistsError:
                    continue
            else:
                raise FileExistsError(errno.EEXIST, "no free temporary name", str(self.out / rel))
            try:
                with os.fdopen(fd, "wb") as f:
                    f.write(data)
                    f.flush()
                    os.fsync(f.fileno())
                os.replace(tmp, name, src_dir_fd=parent, dst_dir_fd=parent)
            except BaseException:
                with contextlib.suppress(OSError):
                    os.unlink(tmp, dir_fd=parent)
                raise
        finally:
            os.close(parent)

    def unlink(self, rel: str) -> None:
        """Remove the file ``rel`` (a link where it was is refused by ``kind`` beforehand; here a
        link is only ever unlinked itself, never followed)."""
        self._remove(os.unlink, rel, FileNotFoundError)

    def remove_empty_dir(self, rel: str) -> None:
        """Remove the folder ``rel`` if it is empty; one that holds anything stays."""
        self._remove(os.rmdir, rel, OSError)

    def _remove(self, remove, rel: str, ignored: type[OSError]) -> None:
        """``remove(name, dir_fd=...)`` on ``rel`` in its folder; nothing where the folder is
        missing, and ``ignored`` errors are let go."""
        parent = self._parent(rel, create=False)
        if parent is None:
            return
        try:
            remove(PurePosixPath(rel).name, dir_fd=parent)
        except ignored:
            pass
        finally:
            os.close(parent)

    # -- the walk --------------------------------------------------------------
    def _parent(self, rel: str, create: bool) -> int | None:
        """A descriptor of ``rel``'s folder (the caller closes it), each step opened without
        following a link; None where a folder on the way is missing and not to be made."""
        parts = PurePosixPath(rel).parts
        if not parts or ".." in parts or PurePosixPath(rel).is_absolute():
            raise InputError(f"--out {self.out}: {rel!r} is not a path inside the folder")
        fd = os.dup(self.fd)
        for i, part in enumerate(parts[:-1]):
            try:
                if create:
                    with contextlib.suppress(FileExistsError):
                        os.mkdir(part, 0o755, dir_fd=fd)
                nxt = os.open(part, _DIR, dir_fd=fd)
            except FileNotFoundError:
                os.close(fd)
                return None
            except OSError as e:
                os.close(fd)
                where = "/".join(parts[: i + 1])
                if e.errno in (errno.ELOOP, errno.ENOTDIR) and self._is_link(where):
                    raise self._link(where) from None
                raise
            os.close(fd)
            fd = nxt
        return fd

    def _is_link(self, rel: str) -> bool:
        return (self.out / rel).is_symlink()

    def _link(self, rel: str) -> InputError:
        return InputError(
            f"--out {self.out} holds {rel}, a symbolic link; tactile-tune writes, deletes and uploads "
            "nothing through a link: remove it, or give a new or empty folder"
        )
