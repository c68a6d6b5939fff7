"""A sweep's Ray Tune state folder: whose it is, what ``--overwrite`` may delete, and
whether ``--resume`` may restore from it.

The marker (``.tactile-tune-sweep``) is written only into a folder the sweep creates, or
one that is empty: a folder already holding files is refused, so the marker can never
claim a user's files.  It names the folder, the sweep it belongs to, the sweep's search
space and MLflow parent run, and its phase (``trials``; ``best`` for ``<sweep>-best``,
a search's confirmation trials).  ``--overwrite`` deletes a folder only when all of that
matches the sweep it discards, and even then only the entries of Ray Tune's layout
(:func:`owned_entries`): a file of anyone else's in the folder, or a link, refuses the
deletion before anything is deleted.

``Tuner.restore`` unpickles ``tuner.pkl`` (and Ray reads more pickles from the folder):
whoever can write the folder can run code in the next ``--resume``.  So a local folder is
restored only when it and everything in it belong to this user and no one else can
write them (:func:`check_trusted`).
"""

from __future__ import annotations

import dataclasses
import grp
import json
import os
import pwd
import re
import stat
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote, urlparse

from tactile_tune.errors import InputError
from tactile_tune.files import atomic_write, reason
from tactile_tune.orchestrator import storage_uri

MARKER = ".tactile-tune-sweep"

# What Ray Tune writes in an experiment folder (ray/tune: tuner_internal, tune_controller,
# the searchers' CKPT_FILE_TMPL, storage's validation marker), and our marker.
_TOP_FILES = re.compile(
    r"(\.tactile-tune-sweep|\.tactile-tune-sweep-\w+\.tmp|\.validate_storage_marker|tuner\.pkl"
    r"|(experiment_state|basic-variant-state|search_gen_state)-[\d_-]+\.json"
    r"|(searcher-state|callback-states)-[\d_-]+\.pkl)"
)
_TRIAL_DIR = re.compile(r"trial_[0-9a-f]+(_\d+)?")  # sweep._trial_dirname: trial_<Ray's trial id>
# A trial's own files (ray.air.constants' EXPR_* files, the TensorBoard log), and its checkpoints.
_TRIAL_FILES = re.compile(
    r"(params\.json|params\.pkl|result\.json|progress\.csv|error\.txt|error\.pkl|events\.out\.tfevents\..+)"
)
_CHECKPOINT_DIR = re.compile(r"checkpoint_\d+")
# What the trainables write in a checkpoint (tactile_tune/checkpoints.py and trainables/nshot.py;
# tests/orchestrator/test_overwrite_safety.py checks that this list names them all).
CHECKPOINT_FILES = frozenset(
    {
        "state.pt",
        "confusion.npy",
        "per_class.json",
        "knowledge.pt",
        "accuracies.csv",
        "task_features.npz",
        "split.json",
        "knowledge_l2.json",
    }
)


@dataclass(frozen=True)
class Owner:
    """What a marker says: the folder it is in, and whose that folder is."""

    folder: str  # the folder's name: the sweep's, or <sweep>-best
    sweep: str  # the sweep it belongs to
    space: str  # its search space ("" in a marker of an older tactile-tune, which named none)
    parent: str = ""  # the MLflow id of the sweep's parent run
    store: str = ""  # the tracking store the run is in (passwords masked), for messages
    phase: str = "trials"  # or "best": the confirmation trials of a search
    created: bool = True  # False: the folder was there, empty, before the marker

    @property
    def legacy(self) -> bool:
        return not self.space


def read(storage: str, folder: str) -> Owner | None:
    """The marker of ``<storage>/<folder>``; None where there is none or it is unreadable."""
    try:
        if "://" not in storage:
            text = (Path(storage) / folder / MARKER).read_text()
        else:
            fs, path = storage_uri.filesystem(storage)
            with fs.open_input_stream(f"{path}/{folder}/{MARKER}") as f:
                text = f.read().decode()
        data = json.loads(text)
        if not isinstance(data, dict) or not isinstance(data.get("sweep"), str):
            return None
        if "folder" not in data:  # the first markers: {"sweep": <the folder's name>}
            return Owner(folder=data["sweep"], sweep=data["sweep"], space="")
        fields = {f.name for f in dataclasses.fields(Owner)}
        return Owner(**{k: v for k, v in data.items() if k in fields})
    except (OSError, ValueError, TypeError, AttributeError):
        return None


def mark(storage: str, owner: Owner) -> None:
    """Write the marker into ``<storage>/<owner.folder>``, before Ray Tune writes there.

    The folder is created; one that exists already must be empty, or hold our marker of
    this very sweep and phase (a resume of a sweep stopped before Ray saved its state).
    """
    where = storage_uri.join(storage, owner.folder)
    mine = read(storage, owner.folder)
    if storage_uri.exists(storage, owner.folder):
        if mine is None:
            if _entries(storage, owner.folder):
                raise InputError(_not_ours(where))
            owner = dataclasses.replace(owner, created=False)
        else:
            _check_claim(where, mine, owner.folder, owner.sweep, owner.space, owner.phase)
            if mine.parent and mine.parent != owner.parent:
                raise InputError(f"{where} holds the state of another run of sweep {owner.sweep!r} ({mine.parent})")
            owner = dataclasses.replace(owner, created=mine.created)
    text = json.dumps(dataclasses.asdict(owner), sort_keys=True).encode()
    if "://" not in storage:
        folder = Path(storage) / owner.folder
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InputError(f"cannot create {folder}: {reason(e)}") from None
        atomic_write(folder / MARKER, lambda f: f.write(text))
        return
    fs, path = storage_uri.filesystem(storage)
    fs.create_dir(f"{path}/{owner.folder}", recursive=True)
    with fs.open_output_stream(f"{path}/{owner.folder}/{MARKER}") as f:
        f.write(text)


def check_claim(storage: str, folder: str, sweep: str, space: str, phase: str = "trials") -> Owner | None:
    """Before a run writes to ``<storage>/<folder>``: the folder, if there, must be this
    sweep's (its marker names this folder, sweep, space and phase) or empty.  Its marker
    (None: no folder, or an empty one); InputError, one line, otherwise."""
    if not storage_uri.exists(storage, folder):
        return None
    where = storage_uri.join(storage, folder)
    local = _local(storage)
    if local is not None and not (local / folder).is_dir():
        raise InputError(_not_ours(where))
    owner = read(storage, folder)
    if owner is None:
        if _entries(storage, folder):
            raise InputError(_not_ours(where))
        return None
    _check_claim(where, owner, folder, sweep, space, phase)
    if owner.legacy and phase != "trials":
        raise InputError(_legacy(where))
    return owner


def _check_claim(where: str, owner: Owner, folder: str, sweep: str, space: str, phase: str) -> None:
    if owner.folder != folder:
        raise InputError(f"{where} holds the marker of another folder ({owner.folder!r}); move it away yourself")
    if owner.space and owner.space != space:
        raise InputError(
            f"{where} holds the state of {owner.space} sweep {owner.sweep!r}, not of a {space} "
            f"sweep; pick another --name or --storage"
        )
    if (owner.phase, owner.sweep) != (phase, sweep) and not owner.legacy:
        if owner.phase == "best":
            what = f"the confirmation trials of sweep {owner.sweep!r}"
        else:
            what = f"the state of sweep {owner.sweep!r}"
        mine = f"the confirmation trials of {sweep!r}" if phase == "best" else f"the state of {sweep!r}"
        raise InputError(f"{where} holds {what}, not {mine}; pick another --name or --storage")


def owned_entries(storage: str, folder: str) -> list[str]:
    """What ``--overwrite`` would delete in ``<storage>/<folder>``: every entry, deepest
    first (the folder itself last, where the marker says we created it).

    Raises InputError, before anything is deleted, for a folder that is a link, for an
    entry that is not Ray Tune's or the trainables' (a file of the user's, a link), and
    for a folder the deletion would fail in."""
    where = storage_uri.join(storage, folder)
    owner = read(storage, folder)
    local = _local(storage)
    if local is not None and (local / folder).is_symlink():
        raise InputError(
            f"--overwrite would delete {where}, which is a symbolic link; tactile-tune does not "
            f"delete through links: remove the link yourself, or pick another --name"
        )
    if owner is None:
        raise InputError(
            f"--overwrite would delete {where}, which holds no marker of this sweep ({MARKER}); "
            f"move it away yourself, or pick another --name"
        )
    if owner.legacy:
        raise InputError(_legacy(where))
    found = _entries(storage, folder)
    for rel, kind in found:
        if kind == "other":
            raise InputError(
                f"--overwrite would delete {where}, but {rel} in it is not a file or a folder: "
                f"move it away yourself, or pick another --name"
            )
        if kind == "link":
            raise InputError(
                f"--overwrite would delete {where}, but {rel} in it is a symbolic link, which "
                f"tactile-tune does not delete through: move it away yourself, or pick another --name"
            )
        if not _known(rel, kind == "dir"):
            raise InputError(
                f"--overwrite would delete {where}, but it holds {rel}, which neither tactile-tune "
                f"nor Ray Tune wrote: move it away yourself, or pick another --name"
            )
    if local is not None:  # rmdir and unlink need write access to the folder they change
        need = [local / folder, *(local / folder / r for r, k in found if k == "dir")]
        for d in [*need, local] if owner.created else need:
            if not os.access(d, os.W_OK | os.X_OK):
                raise InputError(f"--overwrite cannot delete {where}: {d} is not writable")
    paths = sorted((r for r, _ in found), key=lambda r: (-r.count("/"), r))
    return [*paths, ""] if owner.created else paths


def remove(storage: str, folder: str, entries: list[str]) -> None:
    """Delete the entries :func:`owned_entries` vetted ("" is the folder itself), each on its
    own: a file that appeared since is not among them, and its folder then stays."""
    where = storage_uri.join(storage, folder)
    local = _local(storage)
    try:
        if local is not None:
            for rel in entries:
                p = local / folder / rel if rel else local / folder
                if p.is_dir() and not p.is_symlink():
                    p.rmdir()
                else:
                    p.unlink()
            return
        fs, path = storage_uri.filesystem(storage)
        dirs = {r for r, k in _entries(storage, folder) if k == "dir"}
        for rel in entries:
            target = f"{path}/{folder}/{rel}" if rel else f"{path}/{folder}"
            if rel and rel not in dirs:
                fs.delete_file(target)
            else:
                fs.delete_dir(target)
    except OSError as e:
        raise InputError(f"cannot delete {where}: {reason(e)}") from None


def check_trusted(storage: str, folder: str) -> None:
    """Before ``Tuner.restore``: a local state folder, and everything in it, must belong to
    this user and be writable by no one else (a group of the user's own alone excepted),
    with no links inside; InputError, one line, otherwise.

    A folder on an object store (s3://, gs://) is not checked here: who may write it is
    the bucket's access control."""
    local = _local(storage)
    if local is None:
        return
    top = Path(os.path.realpath(local / folder))
    where = storage_uri.join(storage, folder)
    me = os.geteuid()
    own_group = _private_group(me)
    for path in [top, *sorted(top.rglob("*"))]:
        try:
            st = os.lstat(path)
        except OSError as e:
            raise InputError(f"cannot resume from {where}: {path}: {reason(e)}") from None
        rel = path.relative_to(top).as_posix() if path != top else "the folder"
        if stat.S_ISLNK(st.st_mode):
            problem = f"{rel} is a symbolic link"
        elif st.st_uid != me:
            problem = f"{rel} belongs to uid {st.st_uid}, not to this user (uid {me})"
        elif st.st_mode & 0o002 or (st.st_mode & 0o020 and st.st_gid != own_group):
            problem = f"{rel} can be written by others (mode {stat.S_IMODE(st.st_mode):04o})"
        else:
            continue
        raise InputError(
            f"cannot resume from {where}: {problem}; Ray Tune's restore runs code from the "
            f"state folder, so it must be this user's alone (chown, chmod go-w, or move it away)"
        )


def _private_group(uid: int) -> int | None:
    """The user's own group (named after the user, no other members), where there is one:
    a umask of 002 makes files group-writable, and that group is the user alone."""
    try:
        user = pwd.getpwuid(uid)
        group = grp.getgrgid(user.pw_gid)
    except KeyError:
        return None
    if group.gr_name == user.pw_name and set(group.gr_mem) <= {user.pw_name}:
        return group.gr_gid
    return None


def is_empty(storage: str, folder: str) -> bool:
    return not _entries(storage, folder)


def _known(rel: str, is_dir: bool) -> bool:
    """Whether an entry at ``rel`` is of Ray Tune's layout of an experiment folder."""
    parts = rel.split("/")
    if len(parts) == 1:
        return bool((_TRIAL_DIR if is_dir else _TOP_FILES).fullmatch(parts[0]))
    if not _TRIAL_DIR.fullmatch(parts[0]):
        return False
    if len(parts) == 2:
        return bool((_CHECKPOINT_DIR if is_dir else _TRIAL_FILES).fullmatch(parts[1]))
    return len(parts) == 3 and _CHECKPOINT_DIR.fullmatch(parts[1]) and not is_dir and parts[2] in CHECKPOINT_FILES


def _entries(storage: str, folder: str) -> list[tuple[str, str]]:
    """Every entry under the folder, as (relative path, "file" | "dir" | "link" | "other"),
    links not followed."""
    local = _local(storage)
    if local is not None:
        top = local / folder
        out = []
        try:
            for dirpath, dirnames, filenames in os.walk(top, followlinks=False, onerror=_raise):
                for n in dirnames + filenames:
                    p = Path(dirpath, n)
                    mode = os.lstat(p).st_mode
                    kind = (
                        "link"
                        if stat.S_ISLNK(mode)
                        else "dir"
                        if stat.S_ISDIR(mode)
                        else "file"
                        if stat.S_ISREG(mode)
                        else "other"
                    )
                    out.append((p.relative_to(top).as_posix(), kind))
        except OSError as e:
            raise InputError(f"cannot read {top}: {reason(e)}") from None
        return out
    import pyarrow.fs

    fs, path = storage_uri.filesystem(storage)
    base = f"{path}/{folder}"
    try:
        infos = fs.get_file_info(pyarrow.fs.FileSelector(base, recursive=True))
    except OSError as e:
        raise InputError(f"storage {storage} cannot be read: {str(e).splitlines()[0]}") from None
    kinds = {pyarrow.fs.FileType.Directory: "dir", pyarrow.fs.FileType.File: "file"}
    return [(i.path[len(base) + 1 :], kinds.get(i.type, "other")) for i in infos]


def _raise(e: OSError) -> None:
    raise e


def _local(storage: str) -> Path | None:
    """The storage as a local path (a plain path or a ``file://`` URI); None for a remote one."""
    if "://" not in storage:
        return Path(storage)
    if storage.split("://", 1)[0].lower() == "file":
        return Path(unquote(urlparse(storage).path))
    return None


def _not_ours(where: str) -> str:
    return (
        f"{where} already exists and is not a tactile-tune sweep's (no {MARKER} in it); "
        f"move it away, or pick another --name or --storage"
    )


def _legacy(where: str) -> str:
    return (
        f"{where} holds a marker of an older tactile-tune, which names neither the search space "
        f"nor the run it belongs to; move it away yourself, or pick another --name"
    )
