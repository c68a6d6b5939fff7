"""What several e2e tests share: reading a sweep's progress straight from its sqlite store,
signalling a sweep at a chosen point, and a real ``mlflow server`` on 127.0.0.1."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
import urllib.request

import pytest


def sweep_progress(db):
    """(finished children, children with at least one epoch) straight from the store."""
    if not db.exists():
        return 0, 0
    con = sqlite3.connect(db)
    try:
        fin = con.execute(
            "select count(*) from runs r join tags t on r.run_uuid = t.run_uuid "
            "where t.key = 'tactile_tune.role' and t.value = 'trial' "
            "and r.status = 'FINISHED'"
        ).fetchone()[0]
        started = con.execute("select count(distinct run_uuid) from metrics where key = 'train_loss'").fetchone()[0]
        return fin, started
    except sqlite3.OperationalError:
        return 0, 0
    finally:
        con.close()


def interrupt_when(proc, db, sig, point=lambda fin, started, parent: fin >= 1 and started > fin, timeout=240):
    """Send ``sig`` once the store shows ``point(finished, started, parent exists)``, and
    return the command's output. The default point: some trials finished, another mid-way."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        fin, started = sweep_progress(db)
        if point(fin, started, has_parent(db)):
            proc.send_signal(sig)
            return proc.communicate(timeout=120)[0]
        if proc.poll() is not None:
            pytest.fail("the sweep ended before it could be interrupted:\n" + proc.stdout.read())
        time.sleep(0.05)
    proc.kill()
    pytest.fail("the sweep never reached the interruption point")


def has_parent(db) -> bool:
    if not db.exists():
        return False
    con = sqlite3.connect(db)
    try:
        return (
            con.execute("select count(*) from tags where key = 'tactile_tune.role' and value = 'sweep'").fetchone()[0]
            > 0
        )
    except sqlite3.OperationalError:
        return False
    finally:
        con.close()


def server_env():
    # Read at call time: the shared Ray instance puts its auth token in the environment.
    return {
        **os.environ,
        "MLFLOW_DISABLE_TELEMETRY": "true",
        "RAY_USAGE_STATS_ENABLED": "0",
        # MLflow's own HTTP retries would hold each failed write for minutes.
        "MLFLOW_HTTP_REQUEST_MAX_RETRIES": "0",
        "MLFLOW_HTTP_REQUEST_TIMEOUT": "5",
    }


def mlflow_server(tmp_path, port):
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mlflow",
            "server",
            "--backend-store-uri",
            f"sqlite:///{tmp_path / 'server.db'}",
            "--artifacts-destination",
            str(tmp_path / "art"),
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--workers",
            "1",
        ],
        cwd=tmp_path,
        env=server_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    t0 = time.monotonic()
    while time.monotonic() - t0 < 90:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=2) as r:
                if r.status == 200:
                    return proc
        except OSError:
            time.sleep(0.5)
    stop_server(proc)
    pytest.fail("mlflow server did not come up")


def stop_server(proc):
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=30)
