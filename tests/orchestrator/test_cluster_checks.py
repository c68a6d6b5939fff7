"""Unit tests of what a sweep checks about a cluster, its storage and its address.

The functions take plain values (node lists as ``ray.nodes()`` returns them,
URIs), so no Ray is needed here; tests/e2e/test_cluster.py runs them against a
real two-node cluster.
"""

import pytest

from tactile_tune.errors import InputError
from tactile_tune.orchestrator import cluster, storage_uri
from tactile_tune.orchestrator.ray_session import _connect_error, is_client_address
from tactile_tune.orchestrator.sweep import _discard, _storage_path


def _node(cpu, gpu=0, head=False):
    res = {"CPU": cpu, **({"GPU": gpu} if gpu else {}), **({cluster.HEAD_RESOURCE: 1.0} if head else {})}
    return {"NodeID": f"n{cpu}{gpu}{head}", "Alive": True, "Resources": res}


@pytest.mark.parametrize("uri", ["sqlite:////tmp/x/mlflow.db", "file:///tmp/mlruns"])
def test_a_local_store_is_refused_on_several_nodes(uri):
    with pytest.raises(InputError, match="the Ray cluster has 3 nodes"):
        cluster.check_store(uri, nodes=3, client=False)
    cluster.check_store(uri, nodes=1, client=False)  # one node: the store is on it


def test_a_local_store_is_refused_through_a_ray_client():
    with pytest.raises(InputError, match="through a ray:// address"):
        cluster.check_store("sqlite:////tmp/x.db", nodes=1, client=True)


@pytest.mark.parametrize("uri", ["http://head:5000", "https://mlflow.example", "postgresql://db/mlflow"])
def test_a_server_or_database_store_is_fine_anywhere(uri):
    cluster.check_store(uri, nodes=5, client=True)


def test_a_plain_storage_path_on_several_nodes_is_warned_about(capsys):
    cluster.check_storage("/home/me/ray_results", nodes=2)
    assert "--storage /home/me/ray_results is a plain path" in capsys.readouterr().err
    cluster.check_storage("s3://bucket/tactile", nodes=2)
    cluster.check_storage("/home/me/ray_results", nodes=1)
    assert capsys.readouterr().err == ""


def test_a_trial_no_node_can_hold_is_warned_about(capsys):
    nodes = [_node(4, head=True), _node(8, gpu=1)]
    cluster.check_resources(nodes, cpus=2, gpus=0.25)  # the GPU node fits it
    assert capsys.readouterr().err == ""
    cluster.check_resources(nodes, cpus=16, gpus=0)
    assert "no node of the Ray cluster has 16 CPU(s)" in capsys.readouterr().err
    cluster.check_resources([_node(4, head=True)], cpus=1, gpus=1)
    assert "1 CPU(s) and 1 GPU(s)" in capsys.readouterr().err


def test_the_head_is_found_by_its_resource():
    assert cluster.head_node_id([_node(8, gpu=1), _node(4, head=True)]) == "n40True"


def test_an_authentication_refusal_says_how_to_give_the_token():
    # Ray 2.60 puts the GCS's refusal in the text of the cause of a ConnectionError.
    try:
        try:
            raise RuntimeError("Failed to connect to GCS. Last connection error: Traceback ...\n"
                               "ray.exceptions.AuthenticationError: RPC error: InvalidAuthToken: ...")
        except RuntimeError as inner:
            raise ConnectionError("Failed to connect to Ray cluster at 10.0.0.1:6379") from inner
    except ConnectionError as e:
        msg = _connect_error("10.0.0.1:6379", e)
    assert msg.startswith("Ray at 10.0.0.1:6379 refused this process's authentication token")
    assert "RAY_AUTH_MODE=token" in msg and "RAY_AUTH_TOKEN" in msg and "\n" not in msg


def test_another_connection_error_is_one_line(monkeypatch):
    monkeypatch.setenv("RAY_AUTH_MODE", "token")
    msg = _connect_error("h:6379", ConnectionError("Failed to connect\nmore"))
    assert msg == "cannot connect to Ray at h:6379: Failed to connect"
    # A Ray Client that the cluster refuses for its token sees only a timeout.
    msg = _connect_error("ray://h:10001", ConnectionError("ray client connection timeout\nmore"))
    assert msg.startswith("cannot connect to Ray at ray://h:10001: ray client connection timeout (")
    assert "RAY_AUTH_TOKEN" in msg and "\n" not in msg
    monkeypatch.delenv("RAY_AUTH_MODE")
    assert "if the cluster uses token authentication" in _connect_error("h:6379", ConnectionError("x"))


def test_client_addresses():
    assert is_client_address("ray://head:10001")
    assert not is_client_address("head:6379") and not is_client_address("auto")
    assert not is_client_address(None)


def test_storage_through_a_ray_client_must_be_a_uri(tmp_path):
    with pytest.raises(InputError, match="with a ray:// address, give --storage as a URI"):
        _storage_path(str(tmp_path), client=True)
    assert _storage_path("s3://bucket/tactile/", client=True) == "s3://bucket/tactile"
    assert _storage_path(str(tmp_path), client=False) == str(tmp_path.resolve())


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


class _FakeRay:
    """Stands in for ``ray`` in ``ray_session.connect``: ``init`` raises the queued errors."""

    def __init__(self, errors):
        self.errors, self.calls = list(errors), 0

    def is_initialized(self):
        return False

    def init(self, **kw):
        self.calls += 1
        if self.errors:
            raise self.errors.pop(0)

    def get_runtime_context(self):
        return type("Ctx", (), {"gcs_address": "127.0.0.1:6379"})()


START_FAILED = ConnectionAbortedError("Initialization failure from server:\nTraceback ...\nRuntimeError")


@pytest.mark.parametrize("address, errors, calls, ok", [
    ("ray://127.0.0.1:10001", [START_FAILED], 2, True),  # a failed server start: one more try
    ("ray://127.0.0.1:10001", [START_FAILED] * 5, 2, False),  # then the one-line error
    ("ray://127.0.0.1:10001", [ConnectionError("ray client connection timeout")], 1, False),
    ("127.0.0.1:6379", [START_FAILED], 1, False),  # not a Ray Client: nothing to retry
])
def test_a_ray_client_whose_server_failed_to_start_connects_once_more(monkeypatch, address, errors, calls, ok):
    import sys

    from tactile_tune.orchestrator import ray_session

    fake = _FakeRay(errors)
    monkeypatch.setitem(sys.modules, "ray", fake)
    monkeypatch.setattr(ray_session, "check_address", lambda address: None)
    if ok:
        assert ray_session.connect(address) == "127.0.0.1:6379"
    else:
        with pytest.raises(InputError, match=r"^cannot connect to Ray at ") as e:
            ray_session.connect(address)
        assert "\n" not in str(e.value)
    assert fake.calls == calls
