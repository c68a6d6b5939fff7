"""The sweep lock against a shared temp folder: a planted link or someone else's folder is
refused in one line, and no file of the user's is written through it (issue 32, finding 4)."""

import os
import tempfile

import pytest

from tactile_tune.errors import InputError
from tactile_tune.orchestrator import lock
from tactile_tune.orchestrator.lock import lock_path, sweep_lock


@pytest.fixture
def lock_folder(tmp_path, monkeypatch):
    """The lock folder moved under ``tmp_path`` (not yet created): the folder an attacker
    with write access to the temp folder could plant first."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))  # where a $TMPDIR-based lock would go
    root = tmp / f"tactile-tune-locks-{os.getuid()}"
    monkeypatch.setattr(lock, "ROOT", root, raising=False)
    return root


def test_a_planted_link_in_place_of_the_lock_file_is_not_followed(tmp_path, lock_folder):
    victim = tmp_path / "thesis.tex"
    victim.write_text("draft\n")
    folder = str(tmp_path / "ray_results" / "x")
    path = lock_path(folder)
    path.parent.mkdir(mode=0o700)
    path.symlink_to(victim)
    with pytest.raises(InputError, match=r"^the lock file .*\.lock is a symbolic link; remove it, then run again$"):
        with sweep_lock(folder, "x"):
            pass
    assert victim.read_text() == "draft\n"  # not truncated, no lock JSON written into it
    assert path.is_symlink()  # and the link is left for the user to look at


def _open_to_all(root):
    root.mkdir()
    root.chmod(0o777)


def _a_link(root):
    elsewhere = root.parent / "elsewhere"
    elsewhere.mkdir(mode=0o700)
    root.symlink_to(elsewhere)


def _someone_elses(root):
    root.mkdir(mode=0o700)
    os.chown(root, 65534, 65534)


PLANTED = [(_open_to_all, "has mode 0777"), (_a_link, "is a symbolic link")]
if os.geteuid() == 0:  # only root can give a folder away
    PLANTED.append((_someone_elses, "belongs to uid 65534"))


@pytest.mark.parametrize(("plant", "problem"), PLANTED, ids=[p[1] for p in PLANTED])
def test_a_lock_folder_not_this_users_alone_is_refused(tmp_path, lock_folder, plant, problem):
    plant(lock_folder)
    before = sorted(p.name for p in lock_folder.parent.rglob("*"))
    with pytest.raises(InputError) as refused:
        with sweep_lock(str(tmp_path / "ray_results" / "x"), "x"):
            pass
    message = str(refused.value)
    assert message.startswith(f"the lock folder {lock_folder} {problem}; ") and "\n" not in message
    assert sorted(p.name for p in lock_folder.parent.rglob("*")) == before  # no lock file made in it


def test_a_fresh_lock_folder_is_private_and_its_file_too(tmp_path, lock_folder):
    with sweep_lock(str(tmp_path / "x"), "x"):
        assert lock_folder.stat().st_mode & 0o777 == 0o700
        assert lock_path(str(tmp_path / "x")).stat().st_mode & 0o777 == 0o600
