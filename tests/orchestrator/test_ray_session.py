"""Connecting to Ray: one-line errors that say how to give a token, and one more try for a Ray Client
whose server failed to start.  A fake ``ray`` stands in, so no Ray is needed here."""

import pytest

from tactile_tune.errors import InputError
from tactile_tune.orchestrator.ray_session import _connect_error, is_client_address


def test_an_authentication_refusal_says_how_to_give_the_token():
    # Ray 2.60 puts the GCS's refusal in the text of the cause of a ConnectionError.
    try:
        try:
            raise RuntimeError(
                "Failed to connect to GCS. Last connection error: Traceback ...\n"
                "ray.exceptions.AuthenticationError: RPC error: InvalidAuthToken: ..."
            )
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


@pytest.mark.parametrize(
    "address, errors, calls, ok",
    [
        ("ray://127.0.0.1:10001", [START_FAILED], 2, True),  # a failed server start: one more try
        ("ray://127.0.0.1:10001", [START_FAILED] * 5, 2, False),  # then the one-line error
        ("ray://127.0.0.1:10001", [ConnectionError("ray client connection timeout")], 1, False),
        ("127.0.0.1:6379", [START_FAILED], 1, False),  # not a Ray Client: nothing to retry
    ],
)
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
