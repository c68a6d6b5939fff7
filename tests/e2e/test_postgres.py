"""The MLflow tracking server on a real PostgreSQL (docs/cluster.md's recommended store): a
sweep through it killed mid-way and resumed, then report, compare and status from that store.

PostgreSQL's programs must be installed (.ci/run installs them): without them this fails, it
does not skip. The server runs on 127.0.0.1 and a free port, its data in a folder of its own
under /tmp, and is stopped at the end of the module.
"""

import os
import signal
import subprocess
import sys
import time
from collections import Counter

import pytest
from mlflow.tracking import MlflowClient

from tactile_tune.errors import InputError
from tactile_tune.tracking.store import check_reachable
from tests.e2e.helpers import free_port, mlflow_server_on, postgres_server, stop_server

SWEEP = ["run", "glove_grid", "--profile", "smoke", "--study", "lr", "--set", "repeats=2", "--set", "epochs=2"]


@pytest.fixture(scope="module")
def postgres():
    """A fresh PostgreSQL with an empty database ``mlflow``: its ``postgresql://`` URI."""
    import psycopg

    for host, port, user, password in postgres_server():
        with psycopg.connect(
            host=host, port=port, user=user, password=password, dbname="postgres", autocommit=True
        ) as con:
            con.execute("CREATE DATABASE mlflow")
        yield f"postgresql://{user}:{password}@{host}:{port}/mlflow"


def _progress(uri):
    """(finished trial runs, runs with an epoch logged), read from PostgreSQL directly."""
    import psycopg

    with psycopg.connect(uri) as con:
        try:
            fin = con.execute(
                "select count(*) from runs r join tags t on r.run_uuid = t.run_uuid where t.key = "
                "'tactile_tune.role' and t.value = 'trial' and r.status = 'FINISHED'"
            ).fetchone()[0]
            started = con.execute("select count(distinct run_uuid) from metrics where key = 'train_loss'").fetchone()
        except psycopg.errors.UndefinedTable:
            return 0, 0
    return fin, started[0]


def _tactile(tmp_path, *args):
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true", "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("MLFLOW_TRACKING_URI", None)
    return subprocess.Popen(
        [sys.executable, "-m", "tactile_tune.cli", *args],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def test_the_check_reaches_a_real_postgresql_and_names_a_bad_login(postgres):
    check_reachable(postgres)  # driver installed, port open, login accepted: MLflow may create its tables
    with pytest.raises(InputError) as e:  # but report, compare and status would read an empty database
        check_reachable(postgres.replace("postgresql://", "postgresql+psycopg://"), read_only=True)
    assert str(e.value).endswith(
        "/mlflow is not an MLflow store: it has no tables (MLflow's are alembic_version, "
        "experiments, runs); pass --tracking-uri for another store"
    ), str(e.value)
    user, rest = postgres.removeprefix("postgresql://").split(":", 1)
    password, where = rest.split("@", 1)
    with pytest.raises(InputError) as e:
        check_reachable(f"postgresql://{user}:wrong-{password}@{where}")
    assert str(e.value).startswith(f"tracking store postgresql://{user}:***@{where} cannot be opened: ")
    assert 'password authentication failed for user "mlflow"' in str(e.value)
    assert password not in str(e.value)


def test_a_sweep_on_a_postgresql_server_killed_and_resumed_is_recorded_once(
    postgres, ray_address, data_cache, tmp_path
):
    (tmp_path / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    (tmp_path / "server").mkdir()
    port = free_port()
    server = mlflow_server_on(tmp_path / "server", port, postgres.replace("postgresql://", "postgresql+psycopg://"))
    uri = f"http://127.0.0.1:{port}"
    args = [*SWEEP, "--name", "pg", "--address", ray_address, "--tracking-uri", uri]
    try:
        # Killed (SIGKILL: no clean-up) with a trial finished and another mid-way.
        proc = _tactile(tmp_path, *args)
        t0 = time.monotonic()
        while True:
            fin, started = _progress(postgres)
            if fin >= 1 and started > fin:
                break
            if proc.poll() is not None:
                pytest.fail("the sweep ended before it could be killed:\n" + proc.stdout.read())
            if time.monotonic() - t0 > 240:
                proc.kill()
                pytest.fail("the sweep never had a trial finished and another running")
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=60)
        client = MlflowClient(uri)
        exp = client.get_experiment_by_name("glove_grid")
        before = {
            r.info.run_id: r.info.end_time
            for r in client.search_runs(
                [exp.experiment_id], "tags.`tactile_tune.role` = 'trial' and attributes.status = 'FINISHED'"
            )
        }
        assert before

        again = _tactile(tmp_path, *args, "--resume")
        out = again.communicate(timeout=300)[0]
        assert again.returncode == 0, out
        assert "4 of 4 trials finished" in out and "Traceback" not in out, out

        runs = client.search_runs([exp.experiment_id])
        parents = [r for r in runs if r.data.tags["tactile_tune.role"] == "sweep"]
        kids = [r for r in runs if r.data.tags["tactile_tune.role"] == "trial"]
        assert len(parents) == 1 and parents[0].info.status == "FINISHED"
        assert parents[0].data.tags["tactile_tune.coverage"] == "4 of 4 trials"
        keys = Counter(k.data.tags["tactile_tune.trial_key"] for k in kids)
        assert len(keys) == 4 and set(keys.values()) == {1}, keys  # one child run per trial
        for k in kids:
            assert k.info.status == "FINISHED"
            steps = [m.step for m in client.get_metric_history(k.info.run_id, "val_top1")]
            assert sorted(steps) == [1, 2], (k.info.run_name, steps)  # each epoch once
            if k.info.run_id in before:  # finished before the kill: not run again
                assert k.info.end_time == before[k.info.run_id]
            models = client.search_logged_models(
                [exp.experiment_id], filter_string=f"source_run_id = '{k.info.run_id}'"
            )
            assert len(models) == 1
        assert _progress(postgres) == (4, 4)  # all of it is in PostgreSQL
        check_reachable(postgres, read_only=True)  # MLflow's tables now
        assert not (tmp_path / "mlflow.db").exists()

        # report through the server (it reads and logs artifacts) ...
        rep = _tactile(tmp_path, "report", "glove_grid", "--sweep", "pg", "--tracking-uri", uri, "--out", "rep")
        text = rep.communicate(timeout=180)[0]
        assert rep.returncode == 0, text
        assert "Data: SYNTHETIC" in (tmp_path / "rep" / "report.md").read_text()
        # ... and compare and status from the database itself, by its postgresql:// URI.
        cmp = _tactile(tmp_path, "compare", "pg", "pg", "--tracking-uri", postgres)
        text = cmp.communicate(timeout=180)[0]
        assert cmp.returncode == 0, text
        body = [ln for ln in text.splitlines() if ln.startswith("│ lr ")]
        assert body and all("+0.0" in ln for ln in body), text  # against itself
        st = _tactile(tmp_path, "status", "pg", "--tracking-uri", postgres)
        text = st.communicate(timeout=120)[0]
        assert st.returncode == 0, text
        assert "4 finished, 0 running or interrupted, 0 errored, 0 pending, of 4 trials" in text, text
    finally:
        stop_server(server)
