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
