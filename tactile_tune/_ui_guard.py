"""The watchdog between ``tactile-tune ui`` and its ``mlflow server``.

``python -m tactile_tune._ui_guard [--pid-fd N] CMD...`` runs CMD, the server, as the leader of
a session (and so a process group) of its own, and writes the server's pid, which is the
group's id, to file descriptor N. Everything the server starts stays in that group: with
MLflow 3.18 that is a uvicorn worker and, where MLflow's job execution is on, a job runner with
eight huey consumers, none of which starts a session of its own (``ps -eo pid,pgid,sid,ppid,cmd``).
The guard stops the whole group when

- its standard input, a pipe, reaches end of file. ``tactile-tune ui`` holds the only write
  end: it closes it to stop, and the kernel closes it when the ui dies in any way, SIGKILL
  included; or
- the server exits by itself: the workers it leaves behind are stopped too; or
- the guard itself gets SIGTERM or SIGINT.

Stopping is SIGTERM to the group, up to ``GRACE_S`` for it to empty, then SIGKILL.

Should the guard itself be killed (SIGKILL leaves it no say), the ui sees it end and stops
the group by the id it was given (``ui.py``, ``_stop``, with :func:`stop_group`). Only both
killed at once leave the server running.

Why a guard and not ``prctl(PR_SET_PDEATHSIG)`` on the server: that reaches only the process
that asked for it, here the server, whose own workers would outlive it; and it is Linux-only.
The guard runs in a session of its own too (``ui.py``), so that a Ctrl-C or a SIGKILL sent to
the ui's process group does not end it before it has stopped the server.

It imports nothing heavy: it starts in milliseconds and stays small.
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time

GRACE_S = 3.0  # from SIGTERM to SIGKILL: longer than the server and its workers take to stop
POLL_S = 0.2  # how soon a dead ui or a dead server is noticed


def main(cmd: list[str]) -> int:
    pid_fd = None
    if cmd[:1] == ["--pid-fd"]:
        pid_fd, cmd = int(cmd[1]), cmd[2:]
    server = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, start_new_session=True)
    if pid_fd is not None:  # the ui's way to stop the group should this process be killed
        try:
            os.write(pid_fd, f"{server.pid}\n".encode())
        except OSError:  # the ui is gone already: its end of stdin is closed too, and seen below
            pass
        os.close(pid_fd)
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, signal.default_int_handler)
    try:
        while server.poll() is None and not _ui_gone():
            pass
    except KeyboardInterrupt:
        pass
    for sig in (signal.SIGTERM, signal.SIGINT):  # the stop is short and runs to its end
        signal.signal(sig, signal.SIG_IGN)
    _stop_group(server)
    code = server.returncode
    return code if code >= 0 else 128 - code  # killed by signal N: 128 + N, as a shell says


def _ui_gone() -> bool:
    """True once stdin is at end of file: the ui closed its end, or died. Waits up to POLL_S."""
    ready, _, _ = select.select([sys.stdin], [], [], POLL_S)
    return bool(ready) and not os.read(sys.stdin.fileno(), 1)


def _stop_group(server: subprocess.Popen) -> None:
    """SIGTERM to the server's group, ``GRACE_S`` for it to empty, then SIGKILL."""
    deadline = time.monotonic() + GRACE_S
    if _signal_group(server, signal.SIGTERM):
        while _signal_group(server, 0):
            if time.monotonic() > deadline:
                _signal_group(server, signal.SIGKILL)
                break
            time.sleep(0.05)
    server.wait()


def _signal_group(server: subprocess.Popen | int, sig: int) -> bool:
    """Send ``sig`` to the server's group; False when no process is left in it."""
    if isinstance(server, subprocess.Popen):
        server.poll()  # reaps the leader once it exited: a zombie would keep the group alive
    try:
        os.killpg(server if isinstance(server, int) else server.pid, sig)
    except ProcessLookupError:
        return False
    return True


def stop_group(pgid: int) -> bool:
    """The stop of a group that is not our child's (the ui's, once the guard is gone): SIGTERM,
    up to ``GRACE_S`` for it to empty, then SIGKILL. True when anything was left to stop."""
    if not _signal_group(pgid, signal.SIGTERM):
        return False
    deadline = time.monotonic() + GRACE_S
    while _signal_group(pgid, 0):  # a zombie leader counts until its new parent reaps it
        if time.monotonic() > deadline:
            _signal_group(pgid, signal.SIGKILL)
            break
        time.sleep(0.05)
    return True


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
