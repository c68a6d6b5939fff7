"""Ray Tune's storage as a path or a URI (s3://, gs://, file://): join, test, read.

Ray Tune writes its storage through pyarrow filesystems; the checks a sweep makes
before it starts (is there a sweep of this name to resume?) and ``--overwrite``
(``state_folder``) go through the same pyarrow filesystem, so ``s3://bucket/x``
means the same thing to both.  ``pathlib`` would turn ``s3://bucket`` into ``s3:/bucket``.
"""

from __future__ import annotations

import pickletools
from pathlib import Path

from tactile_tune.errors import InputError


def join(storage: str, name: str) -> str:
    return f"{storage}/{name}" if "://" in storage else str(Path(storage) / name)


def exists(storage: str, *parts: str) -> bool:
    if "://" not in storage:
        return Path(storage, *parts).exists()
    import pyarrow.fs

    fs, path = filesystem(storage)
    try:
        return fs.get_file_info("/".join([path, *parts])).type != pyarrow.fs.FileType.NotFound
    except OSError as e:
        raise InputError(f"storage {storage} cannot be read: {str(e).splitlines()[0]}") from None


def whole_pickle(storage: str, *parts: str) -> bool:
    """Whether the file is a complete pickle stream (its STOP reached), read without unpickling.

    Ray Tune writes ``tuner.pkl`` in place, not by rename: a sweep stopped as its Tuner was
    created can leave it empty or cut short, and ``Tuner.restore`` then fails.
    """
    try:
        if "://" not in storage:
            data = Path(storage, *parts).read_bytes()
        else:
            fs, path = filesystem(storage)
            with fs.open_input_stream("/".join([path, *parts])) as f:
                data = f.read()
        for _ in pickletools.genops(data):  # parses opcodes only; raises short of STOP
            pass
        return len(data) > 0
    except (OSError, ValueError, EOFError):
        return False


def filesystem(storage: str):
    """The pyarrow filesystem of a storage URI, and the path in it."""
    import pyarrow
    import pyarrow.fs

    try:
        return pyarrow.fs.FileSystem.from_uri(storage)
    except (OSError, ValueError, pyarrow.ArrowException) as e:
        raise InputError(f"storage {storage} cannot be used: {str(e).splitlines()[0]}") from None
