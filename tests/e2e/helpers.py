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
    """``mlflow server`` on 127.0.0.1:``port`` on a sqlite store under ``tmp_path``."""
    return mlflow_server_on(tmp_path, port, f"sqlite:///{tmp_path / 'server.db'}")


def stop_server(proc):
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=30)


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def postgres_bin() -> str:
    """The folder of PostgreSQL's server programs: on PATH, else Debian's /usr/lib/postgresql/N/bin.
    Missing, the test fails (CI installs PostgreSQL; a skip would hide that it did not)."""
    import glob
    import shutil
    from pathlib import Path

    on_path = shutil.which("initdb")
    if on_path:
        return str(Path(on_path).resolve().parent)
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"), key=lambda p: int(p.split("/")[4]))
    if not found:
        pytest.fail(
            "PostgreSQL is not installed: no initdb on PATH or in /usr/lib/postgresql/*/bin "
            "(Debian: apt-get install postgresql; .ci/run installs it as root)"
        )
    return str(Path(found[-1]).parent)


def postgres_server(user="mlflow", password=None):
    """A generator: a fresh PostgreSQL server on 127.0.0.1 and a free port, its data and socket
    in a new folder under /tmp; yields ``(host, port, user, password)``, then stops the server
    and removes the folder. As root it runs as the ``postgres`` account (initdb refuses root)."""
    import shutil
    import tempfile
    from pathlib import Path

    bindir = postgres_bin()
    password = password or "pw-" + os.urandom(6).hex()
    tmp = Path(tempfile.mkdtemp(prefix="tt-pg-", dir="/tmp"))
    as_user: dict = {}  # subprocess's own switch of user: no runuser, which may be off PATH (/sbin)
    if os.geteuid() == 0:
        import pwd

        try:
            account = pwd.getpwnam("postgres")
        except KeyError:
            shutil.rmtree(tmp)
            pytest.fail("running as root and there is no 'postgres' account to run PostgreSQL as")
        os.chown(tmp, account.pw_uid, account.pw_gid)
        as_user = {"user": account.pw_uid, "group": account.pw_gid, "extra_groups": []}
    pwfile = tmp / "pw"
    pwfile.write_text(password + "\n")
    if as_user:
        os.chown(pwfile, account.pw_uid, account.pw_gid)
    data, port = tmp / "data", free_port()

    def pg(*args, timeout=120):
        return subprocess.run(
            list(args), capture_output=True, text=True, timeout=timeout, env={**os.environ, "LC_ALL": "C"}, **as_user
        )

    r = pg(f"{bindir}/initdb", "-D", str(data), "-U", user, f"--pwfile={pwfile}", "--auth=scram-sha-256", "-E", "UTF8")
    if r.returncode:
        shutil.rmtree(tmp, ignore_errors=True)
        pytest.fail(f"initdb failed: {r.stdout}{r.stderr}")
    opts = f"-h 127.0.0.1 -p {port} -k {tmp} -c fsync=off"  # fsync off: a throwaway test database
    r = pg(f"{bindir}/pg_ctl", "-D", str(data), "-l", str(tmp / "log"), "-o", opts, "-w", "-t", "60", "start")
    try:
        if r.returncode:
            log = (tmp / "log").read_text() if (tmp / "log").exists() else ""
            pytest.fail(f"PostgreSQL did not start: {r.stdout}{r.stderr}{log}")
        yield "127.0.0.1", port, user, password
    finally:
        pg(f"{bindir}/pg_ctl", "-D", str(data), "-m", "fast", "-w", "stop")
        shutil.rmtree(tmp, ignore_errors=True)


def mlflow_server_on(tmp_path, port, backend_uri):
    """``mlflow server`` on 127.0.0.1:``port`` with the backend store ``backend_uri`` (a
    database), its artifacts under ``tmp_path``; stop it with :func:`stop_server`."""
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mlflow",
            "server",
            "--backend-store-uri",
            backend_uri,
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
        stdout=open(tmp_path / "server.log", "w"),  # the server's own; closed with the test's process
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    t0 = time.monotonic()
    while time.monotonic() - t0 < 120:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=2) as r:
                if r.status == 200:
                    return proc
        except OSError:
            if proc.poll() is not None:
                break
            time.sleep(0.5)
    stop_server(proc)
    pytest.fail("mlflow server did not come up:\n" + (tmp_path / "server.log").read_text()[-3000:])
