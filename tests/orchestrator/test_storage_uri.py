"""Ray Tune state on a storage URI: read, marked and discarded through pyarrow, never without our marker."""

import pytest

from tactile_tune.errors import InputError
from tactile_tune.orchestrator import state_folder, storage_uri
from tactile_tune.orchestrator.sweep import _discard


def test_uri_storage_is_read_and_discarded_through_pyarrow(tmp_path):
    from mlflow.tracking import MlflowClient

    uri = f"file://{tmp_path}/st"
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp_id = client.create_experiment("nshot", artifact_location=str(tmp_path / "art"))
    parent = client.create_run(exp_id).info.run_id  # the run the marker names
    assert not storage_uri.exists(uri, "sweep", "tuner.pkl")
    (tmp_path / "st" / "sweep").mkdir(parents=True)
    (tmp_path / "st" / "sweep" / "tuner.pkl").write_bytes(b"state")
    assert storage_uri.exists(uri, "sweep", "tuner.pkl")
    assert storage_uri.join(uri, "sweep") == f"{uri}/sweep"
    (tmp_path / "cache" / "optuna").mkdir(parents=True)
    (tmp_path / "cache" / "optuna" / "sweep.db").write_bytes(b"study")
    # Without our marker the folder is not provably this sweep's: refused, left as it was.
    with pytest.raises(InputError, match="is not a tactile-tune sweep's"):
        _discard(client, exp_id, None, uri, "sweep", "nshot", "u", tmp_path / "cache")
    assert (tmp_path / "st" / "sweep" / "tuner.pkl").exists() and (tmp_path / "cache" / "optuna" / "sweep.db").exists()
    (tmp_path / "st" / "sweep" / "tuner.pkl").unlink()  # a folder with files is never claimed
    (tmp_path / "st" / "sweep").rmdir()
    owner = state_folder.Owner("sweep", "sweep", "nshot", parent)
    state_folder.mark(uri, owner)  # through pyarrow, as a sweep on a storage URI writes it
    (tmp_path / "st" / "sweep" / "tuner.pkl").write_bytes(b"state")
    assert state_folder.read(uri, "sweep") == owner and state_folder.read(uri, "other") is None
    _discard(client, exp_id, None, uri, "sweep", "nshot", "u", tmp_path / "cache")
    assert not (tmp_path / "st" / "sweep").exists()
    assert not (tmp_path / "cache" / "optuna" / "sweep.db").exists()  # a search's study goes too


@pytest.mark.parametrize("as_uri", [False, True])
def test_a_cut_short_tuner_state_is_not_taken_for_a_whole_one(tmp_path, as_uri):
    import pickle

    storage = f"file://{tmp_path}" if as_uri else str(tmp_path)
    (tmp_path / "sweep").mkdir()
    state = pickle.dumps({"_trainable": "train_glove", "_param_space": {"lr": [0.1, 0.01]}})
    assert not storage_uri.whole_pickle(storage, "sweep", "tuner.pkl")  # missing
    for cut in (b"", state[:1], state[: len(state) // 2], state[:-1]):
        (tmp_path / "sweep" / "tuner.pkl").write_bytes(cut)
        assert not storage_uri.whole_pickle(storage, "sweep", "tuner.pkl"), len(cut)
    (tmp_path / "sweep" / "tuner.pkl").write_bytes(state)
    assert storage_uri.whole_pickle(storage, "sweep", "tuner.pkl")


def test_a_sweep_stopped_as_ray_wrote_its_state_resumes_as_a_new_tune_experiment(tmp_path):
    import pickle
    from types import SimpleNamespace

    from tactile_tune.orchestrator.sweep import RunOptions, _check_state

    state_folder.mark(str(tmp_path), state_folder.Owner("sweep", "sweep", "nshot", "run-id"))
    opts = RunOptions(name="sweep")
    plan = SimpleNamespace(space="nshot", search=None)
    (tmp_path / "sweep" / "tuner.pkl").write_bytes(pickle.dumps({"state": 1})[:5])
    assert _check_state(plan, opts, "sqlite:///unused.db", str(tmp_path), "sweep") is False
    (tmp_path / "sweep" / "tuner.pkl").write_bytes(pickle.dumps({"state": 1}))
    assert _check_state(plan, opts, "sqlite:///unused.db", str(tmp_path), "sweep") is True
