"""A real `mlflow server` that dies mid-sweep: nothing is lost, and resume records it once."""

import socket
import subprocess
import sys
import time
from collections import Counter

from mlflow.tracking import MlflowClient

from tests.e2e.helpers import mlflow_server, server_env, stop_server, sweep_progress


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_tracking_server_outage_mid_sweep(tmp_path, ray_address, data_cache):
    (tmp_path / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    port = _free_port()
    uri = f"http://127.0.0.1:{port}"
    args = [
        sys.executable,
        "-m",
        "tactile_tune.cli",
        "run",
        "glove_grid",
        "--profile",
        "smoke",
        "--study",
        "lr",
        "--set",
        "repeats=2",
        "--set",
        "epochs=3",
        "--name",
        "outage",
        "--address",
        ray_address,
        "--tracking-uri",
        uri,
    ]
    server = mlflow_server(tmp_path, port)
    try:
        sweep = subprocess.Popen(
            args, cwd=tmp_path, env=server_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        t0 = time.monotonic()
        while sweep_progress(tmp_path / "server.db")[1] < 1:  # a trial has logged an epoch
            assert sweep.poll() is None, sweep.stdout.read()
            assert time.monotonic() - t0 < 240
            time.sleep(0.3)
        stop_server(server)  # the server goes away mid-sweep
        out = sweep.communicate(timeout=400)[0]
        assert sweep.returncode == 1, out
        assert "Resume with:" in out and "--resume" in out, out

        server = mlflow_server(tmp_path, port)  # back again, same store
        again = subprocess.run(
            args + ["--resume"], cwd=tmp_path, env=server_env(), capture_output=True, text=True, timeout=400
        )
        assert again.returncode == 0, again.stdout + again.stderr
        client = MlflowClient(uri)
        exp = client.get_experiment_by_name("glove_grid")
        runs = client.search_runs([exp.experiment_id])
        kids = [r for r in runs if r.data.tags["tactile_tune.role"] == "trial"]
        keys = Counter(k.data.tags["tactile_tune.trial_key"] for k in kids)
        assert len(keys) == 4 and set(keys.values()) == {1}
        for k in kids:
            assert k.info.status == "FINISHED"
            assert [m.step for m in client.get_metric_history(k.info.run_id, "train_loss")] == [1, 2, 3]
            models = client.search_logged_models(
                [exp.experiment_id], filter_string=f"source_run_id = '{k.info.run_id}'"
            )
            assert len(models) == 1
        parent = next(r for r in runs if r.data.tags["tactile_tune.role"] == "sweep")
        assert parent.data.tags["tactile_tune.coverage"] == "4 of 4 trials"
    finally:
        stop_server(server)
