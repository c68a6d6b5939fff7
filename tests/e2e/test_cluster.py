"""A real two-node Ray cluster and a real `mlflow server`, all on 127.0.0.1.

The cluster (tests/e2e/ray_cluster.py: a head and one worker node, 1 CPU each,
so that two trials need both nodes) runs with token authentication, its own
token and its own temporary folder; every process it starts carries a marker in
its environment, and the module ends by killing exactly those processes.  The
test session's own Ray instance and any other Ray on the machine are left alone.
"""

import json
import os
import random
import secrets
import select
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import time
import uuid
from collections import Counter
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from tests.e2e.helpers import mlflow_server, stop_server

HELPER = Path(__file__).with_name("ray_cluster.py")
SMOKE = ["run", "glove_grid", "--profile", "smoke", "--study", "lr"]


@pytest.fixture(scope="module")
def cluster_env():
    """The environment of every process of this module: loopback only, a private token."""
    marker = uuid.uuid4().hex
    tmp = tempfile.mkdtemp(prefix="tt-cluster-", dir="/tmp")  # short: Ray's socket paths
    env = {k: v for k, v in os.environ.items() if k not in ("RAY_ADDRESS", "MLFLOW_TRACKING_URI")}
    env.update(
        {
            "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
            "RAY_USAGE_STATS_ENABLED": "0",
            "MLFLOW_DISABLE_TELEMETRY": "true",
            "RAY_TMPDIR": tmp,
            "RAY_AUTH_MODE": "token",
            "RAY_AUTH_TOKEN": secrets.token_hex(32),
            "TACTILE_TUNE_TEST_CLUSTER": marker,
            # The head's Ray Client server waits this long for a client's server process
            # (Ray's default 30 s); a CI run once saw it fail on a loaded 2-core machine.
            "RAY_CLIENT_SERVER_CHECK_CHANNEL_TIMEOUT_S": "120",
        }
    )
    yield env
    _kill_marked(marker)
    shutil.rmtree(tmp, ignore_errors=True)


@pytest.fixture(scope="module")
def cluster(cluster_env):
    client_port = _quiet_port()
    proc = subprocess.Popen(
        [sys.executable, str(HELPER), str(client_port)],
        env=cluster_env,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    info = json.loads(_read_line(proc, timeout=180))
    info.update(proc=proc, client=f"ray://127.0.0.1:{client_port}")
    _wait_for_ray_client(info["client"], cluster_env)
    yield info
    try:
        proc.stdin.write("stop\n")
        proc.stdin.close()
        proc.wait(timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        pass  # cluster_env kills whatever is left, by pid


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("mlflow-server")
    port = _quiet_port()
    proc = mlflow_server(tmp, port)
    yield f"http://127.0.0.1:{port}", tmp / "server.db"
    stop_server(proc)


def test_the_cluster_is_on_loopback_only(cluster, cluster_env):
    assert cluster["gcs"].startswith("127.0.0.1:")
    assert cluster["nodes"] == ["127.0.0.1", "127.0.0.1"]
    pids = _marked(cluster_env["TACTILE_TUNE_TEST_CLUSTER"])
    bound = _listening(pids)
    ports = {port for _, port in bound}
    assert int(cluster["gcs"].rsplit(":", 1)[1]) in ports
    assert int(cluster["client"].rsplit(":", 1)[1]) in ports  # the Ray Client server
    assert all(_is_loopback(addr) for addr, _ in bound), bound


def test_a_local_store_is_refused_on_two_nodes(cluster, cluster_env, tmp_path):
    # "auto" finds the cluster through the address file in this module's own RAY_TMPDIR.
    proc = _tactile(cluster_env, tmp_path, *SMOKE, "--address", "auto")
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: tracking store sqlite:///"), proc.stderr
    assert "the Ray cluster has 2 nodes" in lines[0] and "--tracking-uri http://" in lines[0]
    assert os.listdir(tmp_path) == []  # no mlflow.db, no ray_results, no data cache


def test_a_ray_client_sweep_records_through_the_server_from_both_nodes(
    cluster, cluster_env, server, tmp_path, data_cache
):
    (tmp_path / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    uri, _ = server
    proc = _tactile(
        cluster_env,
        tmp_path,
        *SMOKE,
        "--set",
        "epochs=1",
        "--name",
        "client",
        "--address",
        cluster["client"],
        "--tracking-uri",
        uri,
        "--storage",
        f"file://{tmp_path / 'state'}",
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "2 of 2 trials finished, 0 failed." in proc.stdout
    assert not (tmp_path / "mlflow.db").exists()
    client = MlflowClient(uri)
    kids = _children(client, "client")
    assert len(kids) == 2
    nodes = {k.data.tags["tactile_tune.node"] for k in kids}
    assert nodes == {cluster["head"], cluster["worker"]}  # 1 CPU each: one trial per node
    for k in kids:
        assert k.info.status == "FINISHED" and k.data.tags["tactile_tune.device"] == "cpu"
        # The head recorded them, with the K-means files this machine had fitted.
        kmeans = {a.path for a in client.list_artifacts(k.info.run_id, "kmeans")}
        n = k.data.params["n_frames"]
        assert {f"kmeans/test_N{n}.npz", f"kmeans/val_N{n}.json"} <= kmeans
        # MLflow 3 through the server: the run's datasets, its READY logged model with its
        # metrics linked, and the network's best model registered with the alias best.
        run = client.get_run(k.info.run_id)
        contexts = {t.value for d in run.inputs.dataset_inputs for t in d.tags if t.key == "mlflow.data.context"}
        assert contexts == {"training", "validation", "test"}
        model = client.get_logged_model(k.data.tags["tactile_tune.model_id"])
        assert str(model.status) == "READY" and model.source_run_id == k.info.run_id
        assert {m.dataset_name for m in model.metrics if m.key == "test_top1"} == {"glove-synthetic-test"}
    exp = client.get_experiment_by_name("glove_grid").experiment_id
    ranked = client.search_logged_models([exp], order_by=[{"field_name": "metrics.test_top1", "ascending": False}])
    assert {k.data.tags["tactile_tune.model_id"] for k in kids} <= {m.model_id for m in ranked}
    best = client.get_model_version_by_alias("tactile-tune.glove_grid.synthetic.resnet10_v1", "best")
    assert best.run_id in {k.info.run_id for k in kids}


def test_losing_a_worker_node_mid_sweep_costs_only_its_epochs(cluster, cluster_env, server, tmp_path, data_cache):
    (tmp_path / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    uri, db = server
    sweep = _tactile(
        cluster_env,
        tmp_path,
        *SMOKE,
        "--set",
        "epochs=4",
        "--name",
        "lose-node",
        "--address",
        cluster["gcs"],
        "--tracking-uri",
        uri,
        wait=False,
    )
    try:
        victim = _wait_for_trial_on(db, "lose-node", cluster["worker"], sweep)
        cluster["proc"].stdin.write("kill-worker\n")
        cluster["proc"].stdin.flush()
        assert _read_line(cluster["proc"], timeout=60) == "killed"
        out, err = sweep.communicate(timeout=400)
    finally:
        if sweep.poll() is None:
            sweep.kill()
    assert sweep.returncode == 0, out + err
    assert "2 of 2 trials finished, 0 failed." in out
    assert "warning: --storage" in err and "2 nodes" in err  # a plain path on two nodes

    client = MlflowClient(uri)
    kids = _children(client, "lose-node")
    assert sorted(Counter(k.data.tags["tactile_tune.trial_key"] for k in kids).values()) == [1, 1]
    for k in kids:
        assert k.info.status == "FINISHED"
        for metric, want in (
            ("train_loss", [1, 2, 3, 4]),
            ("val_top1", [1, 2, 3, 4]),
            ("epoch_seconds", [1, 2, 3, 4]),
            ("test_top1", [4]),
        ):  # test: at the read epoch
            steps = [m.step for m in client.get_metric_history(k.info.run_id, metric)]
            assert sorted(steps) == want, (k.info.run_name, metric, steps)
    moved = next(k for k in kids if k.info.run_id == victim)
    assert moved.data.tags["tactile_tune.node"] == cluster["head"]  # finished on the survivor


# -- helpers ------------------------------------------------------------------------------


def _quiet_port() -> int:
    """A free port below the kernel's ephemeral range.

    Ray's own processes bind ports the kernel picks from that range; a port picked
    there by binding to 0 could be taken by one of them before our server binds it.
    """
    low = int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    for port in random.sample(range(20000, min(low, 32768)), 200):
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
                return port
            except OSError:
                continue
    raise RuntimeError("no free port")


# A whole Ray Client session: what a ray:// sweep needs of the head before its first task.
_CLIENT_PROBE = """
import sys, ray
ray.init(sys.argv[1], log_to_driver=False)
print(ray.cluster_resources().get("CPU", 0))
ray.shutdown()
"""


def _wait_for_ray_client(address, env, deadline_s=300):
    """Return once a Ray Client session on ``address`` sees both nodes' CPUs.

    The nodes being up (``wait_for_nodes``) says nothing of the head's Ray Client server:
    it starts after them, and on a loaded machine its first client, whose server process
    starts cold, was refused ("Initialization failure from server"). So the module waits
    on a real session, retried until one works, not on a fixed time; a later client
    (the CLI's) finds the server up and its imports warm. The deadline only bounds a
    server that never comes up.
    """
    t0, tries = time.monotonic(), []
    while time.monotonic() - t0 < deadline_s:
        try:
            probe = subprocess.run(
                [sys.executable, "-c", _CLIENT_PROBE, address],
                env=env,
                capture_output=True,
                text=True,
                timeout=max(1, deadline_s - (time.monotonic() - t0)),
            )
        except subprocess.TimeoutExpired:
            break
        if probe.returncode == 0 and probe.stdout.split()[-1:] == ["2.0"]:
            return
        tries.append((probe.stdout + probe.stderr).strip().splitlines()[-1:] or ["?"])
        time.sleep(1)
    pytest.fail(f"the Ray Client server at {address} never served a session: {tries}")


def _tactile(env, cwd, *args, wait=True):
    cmd = [sys.executable, "-m", "tactile_tune.cli", *args]
    if wait:
        return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=400)
    return subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _children(client, sweep):
    exp = client.get_experiment_by_name("glove_grid")
    parent = client.search_runs(
        [exp.experiment_id], f"tags.`tactile_tune.sweep` = '{sweep}' and tags.`tactile_tune.role` = 'sweep'"
    )[0]
    assert parent.info.status == "FINISHED"
    return client.search_runs([exp.experiment_id], f"tags.`mlflow.parentRunId` = '{parent.info.run_id}'")


def _wait_for_trial_on(db, sweep, node, proc, timeout=300):
    """The run id of a trial of ``sweep`` on ``node`` that has logged one or two of its 4 epochs:
    at least two more (seconds each) are to come, time enough to kill the node mid-trial."""
    query = """select r.run_uuid from runs r
               join tags n on n.run_uuid = r.run_uuid and n.key = 'tactile_tune.node'
               join tags s on s.run_uuid = r.run_uuid and s.key = 'tactile_tune.sweep'
               where n.value = ? and s.value = ? and r.status = 'RUNNING'
               and (select count(*) from metrics m where m.run_uuid = r.run_uuid
                    and m.key = 'train_loss') between 1 and 2"""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            pytest.fail("the sweep ended before a trial ran on the worker:\n" + proc.communicate()[1])
        try:
            with sqlite3.connect(db) as con:
                row = con.execute(query, (node, sweep)).fetchone()
        except sqlite3.OperationalError:
            row = None
        if row:
            return row[0]
        time.sleep(0.3)
    pytest.fail("no trial ever ran on the worker node")


def _read_line(proc, timeout):
    ready, _, _ = select.select([proc.stdout], [], [], timeout)
    if not ready:
        pytest.fail(f"no answer from {proc.args} in {timeout} s")
    line = proc.stdout.readline()
    if not line:
        pytest.fail(f"{proc.args} exited with {proc.wait()}")
    return line.strip()


def _marked(marker: str) -> list[int]:
    """Pids of the processes whose environment carries this module's marker."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if f"TACTILE_TUNE_TEST_CLUSTER={marker}".encode() in (entry / "environ").read_bytes():
                    pids.append(int(entry.name))
            except OSError:
                continue
    return pids


def _kill_marked(marker: str) -> None:
    for _ in range(3):
        pids = _marked(marker)
        if not pids:
            return
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        time.sleep(1)


def _listening(pids: list[int]) -> list[tuple[str, int]]:
    """(address in hex as /proc/net/tcp* has it, port) of the TCP sockets these processes listen on."""
    inodes = set()
    for pid in pids:
        try:
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                target = os.readlink(fd)
                if target.startswith("socket:["):
                    inodes.add(target[8:-1])
        except OSError:
            continue
    bound = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            cols = line.split()
            if cols[3] == "0A" and cols[9] in inodes:  # 0A: LISTEN
                addr, port = cols[1].split(":")
                bound.append((addr, int(port, 16)))
    return bound


def _is_loopback(hex_addr: str) -> bool:
    """127.x.x.x (little-endian hex), ::1, or ::ffff:127.x.x.x."""
    if len(hex_addr) == 8:
        return hex_addr.endswith("7F")
    return hex_addr == "00000000000000000000000001000000" or (
        hex_addr.startswith("0000000000000000FFFF0000") and hex_addr.endswith("7F")
    )
