"""atomic_write: the whole file or the old one, flushed to the disk, and one line when the disk refuses;
and what counts as a full disk."""

import errno
import os

import pytest

from tactile_tune.errors import InputError
from tactile_tune.files import atomic_write, is_disk_full, make_dir


def _disk_full(f):
    f.write(b"half a file")
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_a_full_disk_names_the_path_and_leaves_the_old_file_and_no_temp(tmp_path):
    target = tmp_path / "cache.npz"
    target.write_bytes(b"the old cache")
    with pytest.raises(InputError) as e:
        atomic_write(target, _disk_full)
    assert str(e.value) == f"cannot write {target}: no space left on device"
    assert target.read_bytes() == b"the old cache"
    assert os.listdir(tmp_path) == ["cache.npz"]


def test_a_folder_that_refuses_is_one_line_naming_it(tmp_path):
    (tmp_path / "file").write_text("in the way of a folder")
    with pytest.raises(InputError, match=f"cannot write {tmp_path}/file/x.json: not a directory"):
        atomic_write(tmp_path / "file" / "x.json", lambda f: f.write(b"{}"))
    with pytest.raises(InputError, match=f"cannot create folder {tmp_path}/file/sub: not a directory"):
        make_dir(tmp_path / "file" / "sub")


def test_the_file_is_synced_before_the_rename_and_the_folder_after(tmp_path, monkeypatch):
    calls = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(
        os, "fsync", lambda fd: calls.append(("fsync", os.path.isdir(f"/proc/self/fd/{fd}"))) or real_fsync(fd)
    )
    monkeypatch.setattr(os, "replace", lambda a, b: calls.append(("replace",)) or real_replace(a, b))
    atomic_write(tmp_path / "a.json", lambda f: f.write(b"{}"))
    assert calls == [("fsync", False), ("replace",), ("fsync", True)]
    assert (tmp_path / "a.json").read_bytes() == b"{}"


@pytest.mark.parametrize(
    "error, full",
    [
        (OSError(errno.ENOSPC, "No space left on device"), True),
        (OSError(errno.EDQUOT, "Disk quota exceeded"), True),
        (OSError(errno.EACCES, "Permission denied"), False),
        (InputError("cannot write /x/cache.npz: no space left on device"), True),
        ("(sqlite3.OperationalError) database or disk is full", True),
        ("OSError: [Errno 28] Error writing bytes to file.", True),
        ("connection refused", False),
        (None, False),
    ],
)
def test_what_counts_as_a_full_disk(error, full):
    assert is_disk_full(error) is full


def test_a_full_disk_is_found_down_the_exception_chain():
    try:
        try:
            raise OSError(errno.ENOSPC, "No space left on device")
        except OSError as inner:
            raise RuntimeError("the task failed") from inner
    except RuntimeError as outer:
        assert is_disk_full(outer)
