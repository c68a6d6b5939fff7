"""`tactile-tune ui` stops with everything it started: on SIGINT, on SIGTERM, and when killed.

That it serves the store is `test_reports.py`'s; here the server runs on an empty store.
Processes are read from /proc: a process counts by (pid, start time), so a reused pid is not
mistaken for one of ours, and a zombie counts as gone (it is dead; only its parent's, or
init's, reaping is pending).
"""

import os
import signal
import socket
import subprocess
import sys
import time

import pytest
from mlflow.tracking import MlflowClient

pytestmark = pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="reads processes from /proc")

STOP_S = 5  # the promise: everything gone within this long after the signal


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    db = tmp_path_factory.mktemp("ui") / "mlflow.db"
    MlflowClient(f"sqlite:///{db}").search_experiments()  # an empty store
    return f"sqlite:///{db}"


def _procs():
    """{(pid, start time): (ppid, session id)} of every live process."""
    out = {}
    for name in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{name}/stat") as f:
                stat = f.read()
        except OSError:  # it just ended
            continue
        fields = stat[stat.rindex(")") + 2 :].split()  # after "pid (comm) "
        if fields[0] not in "ZX":
            out[int(name), fields[19]] = int(fields[1]), int(fields[3])
    return out


def _family(root):
    """The processes descended from ``root``, and their sessions."""
    procs = _procs()
    kids, todo = set(), [root]
    while todo:
        parent = todo.pop()
        for key, (ppid, _) in procs.items():
            if ppid == parent and key not in kids:
                kids.add(key)
                todo.append(key[0])
    return kids, {procs[k][1] for k in kids}


def _left(kids, sessions):
    """Which of ``kids``, or of anything else in their sessions, is still alive."""
    return sorted(k for k, (_, sid) in _procs().items() if k in kids or sid in sessions)


def _start(store, prefix=()):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        free = s.getsockname()[1]
    cmd = [*prefix, sys.executable, "-m", "tactile_tune.cli", "ui", "--tracking-uri", store, "--port", str(free)]
    proc = subprocess.Popen(
        cmd,
        env={**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true"},
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )  # its own group, to signal as a terminal would
    try:
        lines = []
        while not lines or not lines[-1].startswith("Ctrl-C"):
            lines.append(proc.stdout.readline())
            assert lines[-1], "".join(lines)
        port = int(next(ln for ln in lines if ln.startswith("  http://")).split(":")[2].rstrip("/\n"))
        kids, sessions = _family(proc.pid)
        sessions.add(proc.pid)
        cmdlines = " | ".join(_cmdline(pid) for pid, _ in kids)
        assert "mlflow server" in cmdlines and "uvicorn" in cmdlines, cmdlines  # the server, its worker
    except BaseException:
        proc.kill()  # which stops the server too, as the third test checks
        raise
    return proc, port, kids, sessions


def _cmdline(pid):
    try:
        with open(f"/proc/{pid}/cmdline") as f:
            return f.read().replace("\0", " ")
    except OSError:
        return ""


def _gone_by(deadline, kids, sessions):
    while _left(kids, sessions) and time.monotonic() < deadline:
        time.sleep(0.05)
    return _left(kids, sessions)


def _cleanup(proc, kids, sessions):
    """What the old code left behind must not outlive the test."""
    proc.kill()  # a no-op once it was waited for
    proc.wait()
    proc.stdout.close()
    for pid, _ in _left(kids, sessions):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


# As `tactile-tune ui &` in a script starts it: with SIGINT ignored, which Python then keeps.
# (A plain start and SIGINT: test_reports.py's test_ui_serves_the_store_on_loopback...)
AS_A_SCRIPT_DOES = ("sh", "-c", 'trap "" INT; exec "$@"', "sh")


@pytest.mark.timeout(150)  # the server took 15-75 s to answer on 2 busy cores
@pytest.mark.parametrize("how", ["SIGINT to the group", "SIGTERM to the process"])
def test_ui_stops_with_all_its_processes_within_5_s(store, how):
    proc, port, kids, sessions = _start(store, AS_A_SCRIPT_DOES if how.startswith("SIGINT") else ())
    try:
        t0 = time.monotonic()
        if how.startswith("SIGINT"):
            os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C in a terminal
        else:
            proc.send_signal(signal.SIGTERM)
        try:
            code = proc.wait(timeout=STOP_S)
        except subprocess.TimeoutExpired:
            pytest.fail(f"still running {STOP_S} s after {how}")
        assert code == 0 and "stopping the MLflow UI" in proc.stdout.read()
        left = _gone_by(t0 + STOP_S, kids, sessions)
        assert not left, f"alive {STOP_S} s after {how}: {left} of {sorted(kids)}"
    finally:
        _cleanup(proc, kids, sessions)


@pytest.mark.timeout(150)  # the server took 15-75 s to answer on 2 busy cores
def test_a_killed_ui_leaves_no_server_behind(store):
    proc, port, kids, sessions = _start(store)
    try:
        t0 = time.monotonic()
        proc.kill()
        proc.wait()
        left = _gone_by(t0 + STOP_S, kids, sessions)
        assert not left, f"alive {STOP_S} s after SIGKILL: {left} of {sorted(kids)}"
        with pytest.raises(ConnectionRefusedError):  # the port is free again
            socket.create_connection(("127.0.0.1", port), timeout=2).close()
    finally:
        _cleanup(proc, kids, sessions)


# A server whose whole group ignores SIGTERM: the guard must go on to SIGKILL. The grandchild
# says "up" once it ignores SIGTERM too; it writes to the guard's stdout, which is ours.
STUBBORN = """
import signal, subprocess, sys, time
signal.signal(signal.SIGTERM, signal.SIG_IGN)
subprocess.Popen([sys.executable, "-c", "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
                  "print('up', flush=True); time.sleep(60)"])
time.sleep(60)
"""


@pytest.mark.timeout(30)
def test_the_guard_kills_a_group_that_ignores_sigterm_after_its_grace():
    from tactile_tune._ui_guard import GRACE_S

    read_end, write_end = os.pipe()
    guard = subprocess.Popen(
        [sys.executable, "-m", "tactile_tune._ui_guard", sys.executable, "-c", STUBBORN],
        stdin=read_end,
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    os.close(read_end)
    kids, sessions = set(), set()
    try:
        assert guard.stdout.readline() == "up\n"
        kids, sessions = _family(guard.pid)
        assert len(kids) == 2, kids  # the server and its child
        t0 = time.monotonic()
        os.close(write_end)  # as the ui's exit, or its death, closes it
        assert guard.wait(timeout=GRACE_S + 2) == 128 + signal.SIGKILL
        assert GRACE_S <= time.monotonic() - t0 < GRACE_S + 1
        assert not _gone_by(time.monotonic() + 1, kids, sessions)
    finally:
        _cleanup(guard, kids, sessions)
