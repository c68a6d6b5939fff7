"""Unit tests of ``tactile-tune ui``'s parts that need no MLflow server: the port it picks, the
bad host it refuses before starting anything, and what it says of a server that did not start.
Real sockets and real processes; the whole ui against a real server is in tests/e2e/test_ui.py."""

import signal
import socket
import subprocess
import sys
from types import SimpleNamespace

import pytest
from mlflow.tracking import MlflowClient

from tactile_tune import ui
from tactile_tune.errors import InputError


def test_the_preferred_port_when_it_is_free_else_another():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        taken = s.getsockname()[1]
        other = ui.free_port("127.0.0.1", taken)
        assert other != taken
        with socket.socket() as t:
            t.bind(("127.0.0.1", other))  # the one picked is free
    assert ui.free_port("127.0.0.1", taken) == taken  # released: the preferred one again


def test_a_host_that_does_not_resolve_is_refused_before_a_server_starts(tmp_path, monkeypatch):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    MlflowClient(uri).search_experiments()  # a real, empty store
    started = []
    monkeypatch.setattr(ui, "_start_guarded", lambda *a: started.append(a))
    with pytest.raises(InputError, match="bad --host 'no such host': it does not resolve"):
        ui.serve(uri, "no such host", 5000)
    assert started == []


def _proc(tmp_path, code: str):
    """A real process whose output goes to a log, as the guard's does."""
    log = tmp_path / "server.log"
    with log.open("w") as f:
        proc = subprocess.Popen([sys.executable, "-c", code], stdout=f, stderr=subprocess.STDOUT)
    proc.log = log
    return proc


def test_a_server_that_exits_at_start_is_named_by_its_last_line(tmp_path):
    proc = _proc(tmp_path, "print('starting'); print(); print('Address already in use'); raise SystemExit(1)")
    proc.wait()
    with pytest.raises(InputError, match="^mlflow server did not start: Address already in use$"):
        ui._wait_healthy(proc, "http://127.0.0.1:1")


def test_a_guard_killed_at_start_says_so(tmp_path):
    proc = _proc(tmp_path, "import time; time.sleep(60)")
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    with pytest.raises(InputError, match="guard process was killed by signal 9; the server is stopped with it"):
        ui._wait_healthy(proc, "http://127.0.0.1:1")


def test_the_last_line_is_cut_and_a_missing_log_says_no_output(tmp_path):
    log = tmp_path / "log"
    log.write_text("first\n" + "x" * 500 + "\n\n  \n")
    assert ui._last_line(SimpleNamespace(log=log)) == "x" * 200
    assert ui._last_line(SimpleNamespace(log=tmp_path / "none")) == "no output"
