"""Ray Tune's storage as a path or a URI (s3://, gs://, file://): join, test, delete.

Ray Tune writes its storage through pyarrow filesystems; the checks a sweep makes
before it starts (is there a sweep of this name to resume?) and ``--overwrite``
go through the same pyarrow filesystem, so ``s3://bucket/x`` means the same thing
to both.  ``pathlib`` would turn ``s3://bucket`` into ``s3:/bucket``.
"""

from __future__ import annotations

import json
import pickletools
import shutil
from pathlib import Path

from tactile_tune.errors import InputError
from tactile_tune.files import atomic_write


def join(storage: str, name: str) -> str:
    return f"{storage}/{name}" if "://" in storage else str(Path(storage) / name)


def exists(storage: str, *parts: str) -> bool:
    if "://" not in storage:
        return Path(storage, *parts).exists()
    import pyarrow.fs

    fs, path = _filesystem(storage)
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
            fs, path = _filesystem(storage)
            with fs.open_input_stream("/".join([path, *parts])) as f:
                data = f.read()
        for _ in pickletools.genops(data):  # parses opcodes only; raises short of STOP
            pass
        return len(data) > 0
    except (OSError, ValueError, EOFError):
        return False


MARKER = ".tactile-tune-sweep"  # in a sweep's state folder: written by us, naming the sweep


def mark(storage: str, name: str) -> None:
    """Write the marker that proves ``<storage>/<name>`` is this sweep's, before Ray writes there."""
    text = json.dumps({"sweep": name}).encode()
    if "://" not in storage:
        folder = Path(storage) / name
        folder.mkdir(parents=True, exist_ok=True)
        atomic_write(folder / MARKER, lambda f: f.write(text))
        return
    fs, path = _filesystem(storage)
    fs.create_dir(f"{path}/{name}", recursive=True)
    with fs.open_output_stream(f"{path}/{name}/{MARKER}") as f:
        f.write(text)


def ours(storage: str, name: str) -> bool:
    """Whether ``<storage>/<name>`` holds our marker naming this sweep."""
    try:
        if "://" not in storage:
            text = (Path(storage) / name / MARKER).read_text()
        else:
            fs, path = _filesystem(storage)
            with fs.open_input_stream(f"{path}/{name}/{MARKER}") as f:
                text = f.read().decode()
        return json.loads(text).get("sweep") == name
    except (OSError, ValueError, AttributeError):
        return False


def delete(storage: str, name: str) -> None:
    """Delete the sweep's state folder, only where our marker proves it is this sweep's.

    Raises InputError for a folder of that name without it: another sweep's state from
    before markers, or anything else that happens to be there.
    """
    if not exists(storage, name):
        return
    where = join(storage, name)
    if not ours(storage, name):
        raise InputError(
            f"--overwrite would delete {where}, which holds no marker of this sweep "
            f"({MARKER}); move it away yourself, or pick another --name"
        )
    if "://" not in storage:
        shutil.rmtree(where)
        return
    fs, path = _filesystem(storage)
    fs.delete_dir(f"{path}/{name}")


def _filesystem(storage: str):
    import pyarrow
    import pyarrow.fs

    try:
        return pyarrow.fs.FileSystem.from_uri(storage)
    except (OSError, ValueError, pyarrow.ArrowException) as e:
        raise InputError(f"storage {storage} cannot be used: {str(e).splitlines()[0]}") from None
