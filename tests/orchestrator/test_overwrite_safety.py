"""``--overwrite`` and a new sweep never delete or claim what tactile-tune did not write
(issue 32, findings 1, 2 and 13): the real CLI in a real process, a real sqlite MLflow
store, real folders and links.  Each refusal comes before Ray starts, so these are quick."""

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
from tactile_tune.orchestrator import state_folder
from tactile_tune.orchestrator.sweep import _discard
from tactile_tune.search_spaces.registry import all_spaces
from tactile_tune.tracking import store

RUN = [sys.executable, "-c", "from tactile_tune.cli import entry; entry()"]


def tactile_tune(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true", "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("MLFLOW_TRACKING_URI", None)
    return subprocess.run([*RUN, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def empty_store(tmp_path_factory) -> Path:
    """A real, empty ``mlflow.db`` with both spaces' experiments, made once (MLflow's schema
    migrations take seconds): each test works on a copy."""
    db = tmp_path_factory.mktemp("store") / "mlflow.db"
    client = MlflowClient(f"sqlite:///{db}")
    for space in all_spaces():
        store.experiment_id(client, space)
    return db


@pytest.fixture(autouse=True)
def _store_here(tmp_path, empty_store):
    shutil.copy(empty_store, tmp_path / "mlflow.db")


def a_sweep_record(tmp_path: Path, space: str, name: str, children: int = 2) -> tuple[MlflowClient, str, str]:
    """A sweep's parent run and trial runs in the ``mlflow.db`` under ``tmp_path``, tagged as
    the sweep records them: (client, experiment id, parent run id)."""
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp_id = store.experiment_id(client, space)
    tags = {"tactile_tune.role": "sweep", "tactile_tune.sweep": name, "tactile_tune.space": space}
    parent = client.create_run(exp_id, run_name=name, tags=tags).info.run_id
    for i in range(children):
        kid = {"mlflow.parentRunId": parent, "tactile_tune.role": "trial", "tactile_tune.trial_key": f"k/{i}"}
        client.set_terminated(client.create_run(exp_id, tags=kid).info.run_id, "FINISHED")
    client.set_terminated(parent, "FINISHED")
    return client, exp_id, parent


def a_state_folder(folder: Path, owner: dict) -> list[str]:
    """A state folder laid out as Ray Tune writes one (the names of a real nshot smoke sweep's),
    with a marker saying ``owner``; its files, relative."""
    files = {
        ".tactile-tune-sweep": json.dumps(owner).encode(),
        ".validate_storage_marker": b"",
        "tuner.pkl": pickle.dumps({"_param_space": {}}),
        "experiment_state-2026-12-20_11-43-48.json": b"{}",
        "basic-variant-state-2026-12-20_11-43-48.json": b"{}",
        "trial_9eafa_00000/params.json": b"{}",
        "trial_9eafa_00000/params.pkl": pickle.dumps({}),
        "trial_9eafa_00000/result.json": b"{}",
        "trial_9eafa_00000/progress.csv": b"a\n1\n",
        "trial_9eafa_00000/events.out.tfevents.1797767045.vm": b"",
        "trial_9eafa_00000/checkpoint_000001/knowledge.pt": b"weights",
        "trial_9eafa_00000/checkpoint_000001/split.json": b"{}",
    }
    for rel, data in files.items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_bytes(data)
    return sorted(files)


def marker(folder: str, sweep: str, space: str, parent: str, phase: str = "trials") -> dict:
    return {"folder": folder, "sweep": sweep, "space": space, "parent": parent, "phase": phase, "created": True}


def tree(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def live(client: MlflowClient, *run_ids: str) -> bool:
    return all(client.get_run(r).info.lifecycle_stage == "active" for r in run_ids)


def test_a_new_sweep_does_not_claim_a_folder_that_holds_files(tmp_path, empty_store):
    """The issue's repro: ``st/proj`` holds a thesis; a sweep named ``proj`` must not write its
    marker there (the marker would later prove the whole folder ours to ``--overwrite``)."""
    (tmp_path / "st" / "proj").mkdir(parents=True)
    (tmp_path / "st" / "proj" / "thesis.tex").write_text("draft\n")
    r = tactile_tune(tmp_path, "run", "nshot", "--profile", "smoke", "--name", "proj", "--storage", "st")
    assert r.returncode == 2, r.stdout + r.stderr
    assert r.stderr.splitlines() == [
        f"error: {tmp_path / 'st' / 'proj'} already exists and is not a tactile-tune sweep's "
        f"(no .tactile-tune-sweep in it); move it away, or pick another --name or --storage"
    ]
    assert tree(tmp_path / "st" / "proj") == {"thesis.tex": b"draft\n"}  # no marker, nothing of Ray's
    assert sorted(os.listdir(tmp_path)) == ["mlflow.db", "st"]  # nothing else created
    assert (tmp_path / "mlflow.db").read_bytes() == empty_store.read_bytes()  # no run in the store


def test_overwrite_refuses_a_state_folder_holding_a_file_ray_tune_did_not_write(tmp_path):
    """A state folder marked as this sweep's, as the code before this fix left it for the repro
    (its marker written beside the thesis): ``--overwrite --yes`` deletes nothing."""
    client, _, parent = a_sweep_record(tmp_path, "nshot", "proj")
    folder = tmp_path / "st" / "proj"
    folder.mkdir(parents=True)
    a_state_folder(folder, marker("proj", "proj", "nshot", parent))
    (folder / "thesis.tex").write_text("draft\n")
    before = tree(folder)
    args = ("run", "nshot", "--profile", "smoke", "--name", "proj", "--storage", "st", "--overwrite", "--yes")
    r = tactile_tune(tmp_path, *args)
    assert r.returncode == 2, r.stdout + r.stderr
    assert r.stderr.splitlines() == [
        f"error: --overwrite would delete {folder}, but it holds thesis.tex, which neither "
        f"tactile-tune nor Ray Tune wrote: move it away yourself, or pick another --name"
    ]
    assert tree(folder) == before
    assert live(client, parent)


@pytest.mark.parametrize(
    ("stray", "named"),
    [
        ("trial_9eafa_00000/notes.txt", "trial_9eafa_00000/notes.txt"),
        ("trial_9eafa_00000/checkpoint_000001/thesis.tex", "trial_9eafa_00000/checkpoint_000001/thesis.tex"),
        ("figures/plot.png", "figures"),
    ],
)
def test_discard_deletes_ray_tunes_layout_and_nothing_else(tmp_path, stray, named):
    client, exp_id, parent = a_sweep_record(tmp_path, "nshot", "a")
    folder = tmp_path / "st" / "a"
    folder.mkdir(parents=True)
    a_state_folder(folder, marker("a", "a", "nshot", parent))
    (folder / stray).parent.mkdir(parents=True, exist_ok=True)
    (folder / stray).write_text("mine")
    before = tree(folder)
    found = store.find_parent(client, exp_id, "a")
    with pytest.raises(InputError, match=rf"but it holds {named}, which neither tactile-tune nor Ray Tune wrote"):
        _discard(client, exp_id, found, str(tmp_path / "st"), "a", "nshot", "u", tmp_path / "cache")
    assert tree(folder) == before and live(client, parent)
    shutil.move(folder / named, tmp_path / "kept")  # moved away: now the folder is all Ray Tune's and ours
    _discard(client, exp_id, found, str(tmp_path / "st"), "a", "nshot", "u", tmp_path / "cache")
    assert not folder.exists() and not live(client, parent)
    assert (tmp_path / "st").is_dir()  # the storage folder stays


def test_overwrite_of_a_does_not_delete_another_sweep_called_a_best(tmp_path):
    """Finding 2: ``a-best`` is ``a``'s only where its marker says it holds a's confirmation
    trials; a sweep named ``a-best`` is left alone, and is not offered for deletion."""
    client, exp_id, parent_a = a_sweep_record(tmp_path, "nshot", "a")
    _, _, parent_ab = a_sweep_record(tmp_path, "nshot", "a-best")
    st = tmp_path / "st"
    for name, parent in (("a", parent_a), ("a-best", parent_ab)):
        (st / name).mkdir(parents=True)
        a_state_folder(st / name, marker(name, name, "nshot", parent))
    theirs = tree(st / "a-best")
    r = tactile_tune(tmp_path, "run", "nshot", "--profile", "smoke", "--name", "a", "--storage", "st", "--overwrite")
    assert r.returncode == 2, r.stdout + r.stderr
    assert r.stderr.splitlines() == [
        f"error: --overwrite discards sweep 'a': 2 trial run(s) and the sweep's run, to MLflow's "
        f"trash; {st / 'a'}. In a script, add --yes to confirm"
    ]
    _discard(client, exp_id, store.find_parent(client, exp_id, "a"), str(st), "a", "nshot", "u", tmp_path / "c")
    assert not (st / "a").exists() and tree(st / "a-best") == theirs
    assert not live(client, parent_a) and live(client, parent_ab)


def test_a_confirmation_phase_goes_with_its_sweep(tmp_path):
    client, exp_id, parent = a_sweep_record(tmp_path, "glove_grid", "s")
    st = tmp_path / "st"
    for folder, phase in (("s", "trials"), ("s-best", "best")):
        (st / folder).mkdir(parents=True)
        a_state_folder(st / folder, marker(folder, "s", "glove_grid", parent, phase))
    asked = []
    found = store.find_parent(client, exp_id, "s")
    _discard(client, exp_id, found, str(st), "s", "glove_grid", "u", tmp_path / "c", asked.append)
    assert asked == [
        f"--overwrite discards sweep 's': 2 trial run(s) and the sweep's run, to MLflow's trash; {st / 's'}; "
        f"{st / 's-best'}"
    ]
    assert sorted(os.listdir(st)) == []


def test_overwrite_in_one_space_does_not_delete_a_sweep_of_the_other(tmp_path):
    """Finding 2: ``glove_grid --name a --overwrite`` offered to delete nshot's sweep ``a``."""
    client, _, parent = a_sweep_record(tmp_path, "nshot", "a")
    folder = tmp_path / "st" / "a"
    folder.mkdir(parents=True)
    a_state_folder(folder, marker("a", "a", "nshot", parent))
    before = tree(folder)
    args = ("run", "glove_grid", "--profile", "smoke", "--study", "lr", "--name", "a", "--storage", "st")
    r = tactile_tune(tmp_path, *args, "--overwrite", "--yes")
    assert r.returncode == 2, r.stdout + r.stderr
    assert r.stderr.splitlines() == [
        f"error: {folder} holds the state of nshot sweep 'a', not of a glove_grid sweep; "
        f"pick another --name or --storage"
    ]
    assert tree(folder) == before and live(client, parent)


def test_a_state_folder_of_another_stores_sweep_is_not_deleted(tmp_path):
    """The marker names the parent run: a folder of the same name written by a sweep recorded
    in another store (two stores sharing one storage folder) is not this sweep's."""
    client, exp_id, parent = a_sweep_record(tmp_path, "nshot", "a")
    folder = tmp_path / "st" / "a"
    folder.mkdir(parents=True)
    other = marker("a", "a", "nshot", "0" * 32) | {"store": "sqlite:///elsewhere/mlflow.db"}
    a_state_folder(folder, other)
    before = tree(folder)
    found = store.find_parent(client, exp_id, "a")
    with pytest.raises(InputError, match=r"holds the state of another record of sweep 'a' \(run 0{32} in sqlite:///"):
        _discard(client, exp_id, found, str(tmp_path / "st"), "a", "nshot", "u", tmp_path / "c")
    with pytest.raises(InputError, match="belongs to a sweep recorded in another store"):
        _discard(client, exp_id, None, str(tmp_path / "st"), "a", "nshot", "u", tmp_path / "c")
    assert tree(folder) == before and live(client, parent)


def test_overwrite_of_a_linked_state_folder_refuses_before_trashing_any_run(tmp_path):
    """Finding 13: ``st/a`` a link to the real folder gave an OSError traceback from rmtree,
    after the sweep's MLflow runs were already in the trash."""
    client, exp_id, parent = a_sweep_record(tmp_path, "nshot", "a")
    real = tmp_path / "bigdisk" / "a"
    real.mkdir(parents=True)
    a_state_folder(real, marker("a", "a", "nshot", parent))
    (tmp_path / "st").mkdir()
    (tmp_path / "st" / "a").symlink_to(real, target_is_directory=True)
    before = tree(real)
    kids = [r.info.run_id for r in store.children(client, exp_id, parent)]
    args = ("run", "nshot", "--profile", "smoke", "--name", "a", "--storage", "st", "--overwrite", "--yes")
    r = tactile_tune(tmp_path, *args)
    assert r.returncode == 2, r.stdout + r.stderr
    assert r.stderr.splitlines() == [
        f"error: --overwrite would delete {tmp_path / 'st' / 'a'}, which is a symbolic link; tactile-tune "
        f"does not delete through links: remove the link yourself, or pick another --name"
    ]
    assert tree(real) == before and (tmp_path / "st" / "a").is_symlink()
    assert live(client, parent, *kids)


def test_the_layout_names_every_file_the_trainables_checkpoint():
    """state_folder.CHECKPOINT_FILES must follow tactile_tune/checkpoints.py, or --overwrite
    would refuse a sweep's own checkpoints."""
    from tactile_tune import checkpoints
    from tactile_tune.trainables.nshot import L2_FILE

    written = {v for k, v in vars(checkpoints).items() if k.endswith("_FILE") and isinstance(v, str)}
    assert written | {L2_FILE} == state_folder.CHECKPOINT_FILES
