"""Ray Tune state on a storage URI: read, marked and discarded through pyarrow, never without our marker."""

import pytest

from tactile_tune.errors import InputError
from tactile_tune.orchestrator import storage_uri
from tactile_tune.orchestrator.sweep import _discard


def test_uri_storage_is_read_and_discarded_through_pyarrow(tmp_path):
    uri = f"file://{tmp_path}"
    assert not storage_uri.exists(uri, "sweep", "tuner.pkl")
    (tmp_path / "sweep").mkdir()
    (tmp_path / "sweep" / "tuner.pkl").write_bytes(b"state")
    assert storage_uri.exists(uri, "sweep", "tuner.pkl")
    assert storage_uri.join(uri, "sweep") == f"{uri}/sweep"
    (tmp_path / "cache" / "optuna").mkdir(parents=True)
    (tmp_path / "cache" / "optuna" / "sweep.db").write_bytes(b"study")
    # Without our marker the folder is not provably this sweep's: refused, left as it was.
    with pytest.raises(InputError, match="holds no marker of this sweep"):
        _discard(None, None, None, uri, "sweep", tmp_path / "cache")
    assert (tmp_path / "sweep" / "tuner.pkl").exists() and (tmp_path / "cache" / "optuna" / "sweep.db").exists()
    storage_uri.mark(uri, "sweep")  # through pyarrow, as a sweep on a storage URI writes it
    assert storage_uri.ours(uri, "sweep") and not storage_uri.ours(uri, "other")
    _discard(None, None, None, uri, "sweep", tmp_path / "cache")
    assert not (tmp_path / "sweep").exists()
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

    from tactile_tune.orchestrator.sweep import RunOptions, _check_state

    (tmp_path / "sweep").mkdir()
    opts = RunOptions(name="sweep")
    (tmp_path / "sweep" / "tuner.pkl").write_bytes(pickle.dumps({"state": 1})[:5])
    assert _check_state(None, opts, "sqlite:///unused.db", str(tmp_path), "sweep") is False
    (tmp_path / "sweep" / "tuner.pkl").write_bytes(pickle.dumps({"state": 1}))
    assert _check_state(None, opts, "sqlite:///unused.db", str(tmp_path), "sweep") is True
