"""SIGKILL of the guard between `tactile-tune ui` and its `mlflow server` leaves no server behind
(issue 32, finding 14): the ui sees its guard end and stops the server's process group itself,
by the id the guard gave it. A real `tactile-tune ui` on 127.0.0.1 and a real SIGKILL; processes
are read from /proc, each by (pid, start time) so that a reused pid is not taken for ours, and a
zombie counts as gone."""

import os
import signal
import socket
import subprocess
import sys
import time

import pytest
from mlflow.tracking import MlflowClient

pytestmark = pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="reads processes from /proc")

STOP_S = 5  # docs/reports.md: everything gone within this long


def _live():
    """{(pid, start time): parent pid} of every live process that is not a zombie."""
    out = {}
    for name in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{name}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] not in "ZX":
            out[int(name), fields[19]] = int(fields[1])
    return out


def _descendants(root):
    procs, found, todo = _live(), set(), [root]
    while todo:
        parent = todo.pop()
        for key, ppid in procs.items():
            if ppid == parent and key not in found:
                found.add(key)
                todo.append(key[0])
    return found


def _cmdline(pid):
    try:
        with open(f"/proc/{pid}/cmdline") as f:
            return f.read().replace("\0", " ")
    except OSError:
        return ""


@pytest.mark.timeout(150)  # the server took 15-75 s to answer on 2 busy cores
def test_a_killed_guard_leaves_no_server_behind(tmp_path):
    store = f"sqlite:///{tmp_path / 'mlflow.db'}"
    MlflowClient(store).search_experiments()  # an empty store
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    ui = subprocess.Popen(
        [sys.executable, "-m", "tactile_tune.cli", "ui", "--tracking-uri", store, "--port", str(port)],
        env={**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true"},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    family = set()
    try:
        lines = []
        while not lines or not lines[-1].startswith("Ctrl-C"):
            lines.append(ui.stdout.readline())
            assert lines[-1], "".join(lines) + ui.stderr.read()
        family = _descendants(ui.pid)
        (guard,) = [pid for pid, _ in family if "tactile_tune._ui_guard" in _cmdline(pid)]
        cmdlines = " | ".join(_cmdline(pid) for pid, _ in family)
        assert "mlflow server" in cmdlines and "uvicorn" in cmdlines, cmdlines

        t0 = time.monotonic()
        os.kill(guard, signal.SIGKILL)
        code = ui.wait(timeout=STOP_S + 5)
        while (left := family & set(_live())) and time.monotonic() < t0 + STOP_S:
            time.sleep(0.05)
        assert not left, f"alive {STOP_S} s after the guard's SIGKILL: {sorted(left)}"
        with pytest.raises(ConnectionRefusedError):  # the port is free again
            socket.create_connection(("127.0.0.1", port), timeout=2).close()
        err = ui.stderr.read()
        assert code == 2 and err == (
            "error: the MLflow UI's guard process was killed by signal 9; the server is stopped with it\n"
        ), (code, err)
    finally:
        ui.kill()
        ui.wait()
        for pid, _ in family & set(_live()):  # what the old code left must not outlive the test
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
