"""``tactile-tune ui``: the real ``mlflow server`` on the project's store, on loopback."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
import urllib.request

import click

from tactile_tune.errors import InputError
from tactile_tune.tracking.record import open_store
from tactile_tune.tracking.store import redact

START_TIMEOUT_S = 60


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
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true"}
    cmd = [sys.executable, "-m", "mlflow", "server", "--backend-store-uri", uri,
           "--host", host, "--port", str(chosen), "--workers", "1"]
    # Its own process group: Ctrl-C reaches us, and we stop the server and its workers.
    # The server's log goes to a file: a pipe nobody reads would fill and stall it.
    log = Path(tempfile.mkstemp(prefix="tactile-tune-ui-", suffix=".log")[1])
    with log.open("w") as fh:
        proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=fh, stderr=subprocess.STDOUT)
    proc.log = log
    stop = _stopper(proc)
    signal.signal(signal.SIGTERM, lambda *_: stop() or sys.exit(0))
    try:
        url = f"http://{host if ':' not in host else f'[{host}]'}:{chosen}"
        _wait_healthy(proc, url)
        exps = [e for e in client.search_experiments() if e.name != "Default"]
        click.echo(f"MLflow UI on {uri}\n  {url}/")
        for e in exps:
            click.echo(f"  {url}/#/experiments/{e.experiment_id}?workflowType=machine_learning  ({e.name})")
        if host not in ("127.0.0.1", "localhost", "::1"):
            click.echo(f"warning: listening on {host}, reachable from the network, with no "
                       f"authentication", err=True)
        click.echo("Ctrl-C to stop.")
        proc.wait()
        if proc.returncode not in (0, -signal.SIGINT, -signal.SIGTERM):
            raise InputError(f"mlflow server exited with code {proc.returncode}: {_last_line(proc)}")
    except KeyboardInterrupt:
        click.echo("stopping the MLflow UI")
    finally:
        stop()


def _stopper(proc):
    def stop():
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGTERM)
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            except ProcessLookupError:
                pass
        proc.log.unlink(missing_ok=True)
    return stop


def _wait_healthy(proc, url: str) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise InputError(f"mlflow server did not start: {_last_line(proc)}")
        try:
            with urllib.request.urlopen(f"{url}/health", timeout=2) as r:
                if r.status == 200:
                    return
        except OSError:
            pass
        time.sleep(0.3)
    raise InputError(f"mlflow server did not answer on {url} within {START_TIMEOUT_S} s")


def _last_line(proc) -> str:
    try:
        text = proc.log.read_text(errors="replace")
    except OSError:
        text = ""
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1][:200] if lines else "no output"
