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


HOLD = """
import sys, time
from tactile_tune.orchestrator.lock import sweep_lock
with sweep_lock(sys.argv[1], "x"):
    print("held", flush=True)
    time.sleep(60)
"""


def test_one_lock_per_state_folder_however_it_is_named_and_whatever_tmpdir_says(tmp_path, monkeypatch):
    """Issue 32, finding 8: a run holding ``file:///abs/st/x`` under one $TMPDIR blocks a run
    of ``/abs/link/x`` (``link`` -> ``st``) under another: both name one folder."""
    import signal
    import subprocess
    import sys

    (tmp_path / "st").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "st", target_is_directory=True)
    for t in ("tmp-a", "tmp-b"):
        (tmp_path / t).mkdir()
    env = {**os.environ, "TMPDIR": str(tmp_path / "tmp-a")}
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLD, f"file://{tmp_path}/st/x"], stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        assert proc.stdout.readline().strip() == "held"
        monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp-b"))
        monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp-b"))
        for alias in (str(tmp_path / "link" / "x"), f"file://{tmp_path}/st/x/", str(tmp_path / "st" / "x")):
            with pytest.raises(InputError, match=rf"a run of sweep 'x' is already running \(pid {proc.pid}, "):
                with sweep_lock(alias, "x"):
                    pass
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    with sweep_lock(str(tmp_path / "link" / "x"), "x"):  # the killed run's lock is stale
        pass
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["link", "st", "tmp-a", "tmp-b"]  # nothing left here
