"""``tactile-tune ui``: the real ``mlflow server`` on the project's store, on loopback.

The server runs under ``tactile_tune._ui_guard``, whose stdin is a pipe only this process
writes to. Closing our end stops the server and all its workers; so does our death in any
way, SIGKILL included, since the kernel closes the pipe then. Stopping takes at most about
3.5 s (SIGTERM to the server's process group, 3 s, SIGKILL: the guard's docstring). Should
the guard be killed instead, we stop that group ourselves, by the id the guard gave us.

Ctrl-C (SIGINT) and SIGTERM both stop the UI, even when SIGINT was inherited ignored, as a
script's ``tactile-tune ui &`` inherits it: the UI prints "stopping the MLflow UI" and exits
with code 0, since a stop asked for is how a UI ends. (130 is for a sweep that was
interrupted with work left to do.) Only the main thread waits on the guard; the signal
handlers just raise ``KeyboardInterrupt`` into it.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import click

from tactile_tune._ui_guard import stop_group
from tactile_tune.errors import InputError
from tactile_tune.tracking.store import open_store, redact

START_TIMEOUT_S = 60
GUARD_STOP_S = 4.5  # the guard's stop takes at most 3 s and its polling; more means it hangs


def free_port(host: str, preferred: int) -> int:
    """``preferred`` if nothing listens there, else a port the OS picks."""
    for port in (preferred, 0):
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
            try:
                s.bind((host, port))
            except OSError:
                continue
            return s.getsockname()[1]
    raise InputError(f"cannot bind to {host}: no free port")


def serve(uri: str | None, host: str, port: int) -> None:
    """Start the server, print its URL, and stop it cleanly on Ctrl-C or SIGTERM."""
    uri, client = open_store(uri)
    if uri.startswith(("http://", "https://")):
        click.echo(f"The tracking server has its own UI: {redact(uri)}")
        return
    try:
        socket.getaddrinfo(host, None)
    except OSError:
        raise InputError(f"bad --host {host!r}: it does not resolve") from None
    chosen = free_port(host, port)
    if chosen != port:
        click.echo(f"port {port} is taken; using {chosen}")
    # No job runner unless asked for: its eight huey consumers run MLflow's GenAI jobs
    # (judges, trace roll-ups), which tactile-tune records none of, and on 2 busy cores they
    # held the server's first answer back past START_TIMEOUT_S (docs/reports.md, "ui").
    env = {"MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false", **os.environ, "MLFLOW_DISABLE_TELEMETRY": "true"}
    cmd = [
        sys.executable,
        "-m",
        "mlflow",
        "server",
        "--backend-store-uri",
        uri,
        "--host",
        host,
        "--port",
        str(chosen),
        "--workers",
        "1",
    ]
    # Both stop us the same way, as KeyboardInterrupt in this thread, the one that waits on
    # the guard. SIGINT too where it came ignored, as a script's `tactile-tune ui &` gets it.
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.default_int_handler)
    # The server's log goes to a file: a pipe nobody reads would fill and stall it.
    log = Path(tempfile.mkstemp(prefix="tactile-tune-ui-", suffix=".log")[1])
    proc = _start_guarded(cmd, env, log)
    try:
        url = f"http://{host if ':' not in host else f'[{host}]'}:{chosen}"
        _wait_healthy(proc, url)
        exps = [e for e in client.search_experiments() if e.name != "Default"]
        click.echo(f"MLflow UI on {uri}\n  {url}/")
        for e in exps:
            click.echo(f"  {url}/#/experiments/{e.experiment_id}?workflowType=machine_learning  ({e.name})")
        if host not in ("127.0.0.1", "localhost", "::1"):
            click.echo(f"warning: listening on {host}, reachable from the network, with no authentication", err=True)
        click.echo("Ctrl-C to stop.")
        proc.wait()  # returns only if the server ended by itself, or the guard was killed
        if proc.returncode < 0:
            raise InputError(_killed(proc))
        if proc.returncode not in (0, 128 + signal.SIGINT, 128 + signal.SIGTERM):
            raise InputError(f"mlflow server exited with code {proc.returncode}: {_last_line(proc)}")
    except KeyboardInterrupt:
        click.echo("stopping the MLflow UI")
    finally:
        _stop(proc)


def _start_guarded(cmd: list[str], env: dict, log: Path) -> subprocess.Popen:
    """The guard running ``cmd``, with ``proc.stop_fd``, our end of its stdin, ``proc.log``, and
    ``proc.server_group``, the server's process group (None if the guard died before it said)."""
    read_end, write_end = os.pipe()  # not inherited: the guard gets read_end as its stdin only
    pid_read, pid_write = os.pipe()  # the guard writes the server's group id here, once
    try:
        with log.open("w") as fh:
            # A session of its own: a Ctrl-C or a kill sent to our group does not reach it.
            proc = subprocess.Popen(
                [sys.executable, "-m", "tactile_tune._ui_guard", "--pid-fd", str(pid_write), *cmd],
                env=env,
                stdin=read_end,
                stdout=fh,
                stderr=subprocess.STDOUT,
                start_new_session=True,
                pass_fds=(pid_write,),
            )
    except BaseException:
        os.close(write_end)
        os.close(pid_read)
        log.unlink(missing_ok=True)
        raise
    finally:
        os.close(read_end)
        os.close(pid_write)
    with os.fdopen(pid_read) as said:  # end of file at once should the guard die first
        line = said.readline().strip()
    proc.stop_fd, proc.log, proc.server_group = write_end, log, int(line) if line.isdigit() else None
    return proc


def _stop(proc: subprocess.Popen) -> None:
    """Close the guard's stdin, which stops the server group, and wait for the guard. A guard
    that was killed could not stop the group: it is stopped here, by the id the guard gave."""
    os.close(proc.stop_fd)
    try:
        proc.wait(timeout=GUARD_STOP_S)
    except subprocess.TimeoutExpired:  # a hung guard: killed, and its group stopped below
        proc.kill()
        proc.wait()
        click.echo("warning: the MLflow server's guard did not stop; stopping the server directly", err=True)
    if proc.returncode < 0 and proc.server_group is not None:
        stop_group(proc.server_group)
    proc.log.unlink(missing_ok=True)


def _wait_healthy(proc, url: str) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise InputError(
                _killed(proc) if proc.returncode < 0 else f"mlflow server did not start: {_last_line(proc)}"
            )
        try:
            with urllib.request.urlopen(f"{url}/health", timeout=2) as r:
                if r.status == 200:
                    return
        except OSError:
            pass
        time.sleep(0.3)
    raise InputError(f"mlflow server did not answer on {url} within {START_TIMEOUT_S} s")


def _killed(proc) -> str:
    """A guard that was killed: ``_stop``, which runs before this is shown, stops the server."""
    return f"the MLflow UI's guard process was killed by signal {-proc.returncode}; the server is stopped with it"


def _last_line(proc) -> str:
    try:
        text = proc.log.read_text(errors="replace")
    except OSError:
        text = ""
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1][:200] if lines else "no output"
