"""``--resume`` restores only from a state folder that is this user's alone (issue 32,
finding 5): ``Tuner.restore`` unpickles ``tuner.pkl``, so whoever can write the folder
can run code in the resume.  The real CLI in a real process, a real sqlite store."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from tactile_tune.errors import InputError
from tactile_tune.tracking import store

try:
    from tactile_tune.orchestrator import state_folder
except ImportError:  # the code before the fix, which the CLI tests below also run against
    state_folder = None

RUN = [sys.executable, "-c", "from tactile_tune.cli import entry; entry()"]


class Payload:
    """Unpickling this writes ``self.path``: code from the state folder, run by a restore."""

    def __init__(self, path: Path):
        self.path = str(path)

    def __reduce__(self):
        return exec, (f"open({self.path!r}, 'w').write('ran')",)


def a_resumable_sweep(tmp_path: Path) -> tuple[Path, Path]:
    """nshot sweep ``a``: its parent run in a real ``mlflow.db``, and a state folder marked as
    its own whose ``tuner.pkl`` runs a payload when unpickled; (the folder, the payload's file)."""
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp_id = store.experiment_id(client, "nshot")
    tags = {"tactile_tune.role": "sweep", "tactile_tune.sweep": "a", "tactile_tune.space": "nshot"}
    parent = client.create_run(exp_id, run_name="a", tags=tags).info.run_id
    client.set_terminated(parent, "KILLED")
    folder = tmp_path / "st" / "a"
    folder.mkdir(parents=True)
    owner = {"folder": "a", "sweep": "a", "space": "nshot", "parent": parent, "phase": "trials", "created": True}
    (folder / ".tactile-tune-sweep").write_text(json.dumps(owner))
    pwned = tmp_path / "PWNED"
    (folder / "tuner.pkl").write_bytes(pickle.dumps(Payload(pwned)))
    (folder / "trial_9eafa_00000").mkdir()
    (folder / "trial_9eafa_00000" / "params.json").write_text("{}")
    for p in (folder, *folder.rglob("*")):
        p.chmod(0o755 if p.is_dir() else 0o644)
    return folder, pwned


def _open_to_others(path: Path) -> None:
    path.chmod(0o777 if path.is_dir() else 0o666)


def _given_away(path: Path) -> None:
    os.chown(path, 65534, 65534)


CASES = [
    ("tuner.pkl", _open_to_others, "tuner.pkl can be written by others (mode 0666)"),
    ("", _open_to_others, "the folder can be written by others (mode 0777)"),
    ("trial_9eafa_00000/params.json", _open_to_others, "trial_9eafa_00000/params.json can be written by others"),
]
if os.geteuid() == 0:  # only root can give a file away
    CASES.append(("tuner.pkl", _given_away, f"tuner.pkl belongs to uid 65534, not to this user (uid {os.geteuid()})"))


@pytest.mark.parametrize(("where", "plant", "problem"), CASES, ids=[c[2].split(" (")[0] for c in CASES])
def test_resume_refuses_a_state_folder_others_can_write(tmp_path, where, plant, problem):
    folder, pwned = a_resumable_sweep(tmp_path)
    plant(folder / where if where else folder)
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true", "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("MLFLOW_TRACKING_URI", None)
    args = ("run", "nshot", "--profile", "smoke", "--name", "a", "--storage", "st", "--resume")
    r = subprocess.run([*RUN, *args], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert not pwned.exists(), "the resume ran code from the state folder"
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: cannot resume from {folder}: {problem}"), lines
    assert lines[0].endswith(
        "Ray Tune's restore runs code from the state folder, so it must be this user's alone "
        "(chown, chmod go-w, or move it away)"
    )


def test_a_folder_of_this_users_alone_is_trusted(tmp_path):
    folder, _ = a_resumable_sweep(tmp_path)
    state_folder.check_trusted(str(tmp_path / "st"), "a")  # 0755 folders, 0644 files, all ours
    state_folder.check_trusted(f"file://{tmp_path}/st", "a")  # the same through a file:// URI
    (tmp_path / "link").symlink_to(tmp_path / "st", target_is_directory=True)
    state_folder.check_trusted(str(tmp_path / "link"), "a")  # a linked storage: its target is checked
    (folder / "trial_9eafa_00000" / "planted").symlink_to(tmp_path / "mlflow.db")
    with pytest.raises(InputError, match="trial_9eafa_00000/planted is a symbolic link"):
        state_folder.check_trusted(str(tmp_path / "st"), "a")


def test_group_write_is_trusted_only_for_the_users_own_group(tmp_path):
    """As root (as on the project's machines and CI): chgrp to a group of others needs it."""
    import grp
    import pwd

    folder, _ = a_resumable_sweep(tmp_path)
    me = pwd.getpwuid(os.geteuid())
    own = grp.getgrgid(me.pw_gid)
    assert own.gr_name == me.pw_name and not set(own.gr_mem) - {me.pw_name}  # root's own group, alone
    (folder / "tuner.pkl").chmod(0o664)  # a umask of 002
    state_folder.check_trusted(str(tmp_path / "st"), "a")
    shutil.chown(folder / "tuner.pkl", group=grp.getgrnam("nogroup").gr_gid)
    with pytest.raises(InputError, match=r"tuner.pkl can be written by others \(mode 0664\)"):
        state_folder.check_trusted(str(tmp_path / "st"), "a")
