"""Interrupted sweeps resume exactly once: real processes, real SIGKILL, SIGINT and SIGTERM."""

import os
import signal
import subprocess
import sys
from collections import Counter
from pathlib import Path

from mlflow.tracking import MlflowClient

from tests.e2e.helpers import free_port, interrupt_when, mlflow_server, stop_server, sweep_progress

ARGS = ["run", "glove_grid", "--profile", "smoke", "--study", "lr", "--set", "repeats=2", "--set", "epochs=3"]
# The console script, as a user or a scheduler starts it (its entry() ends with os._exit).
TACTILE_TUNE = str(Path(sys.executable).parent / "tactile-tune")
REPO = Path(__file__).resolve().parents[2]


def _start(tmp_path, ray_address, name, *extra, command=(TACTILE_TUNE,), args=ARGS):
    env = {
        **os.environ,
        "MLFLOW_DISABLE_TELEMETRY": "true",
        "RAY_USAGE_STATS_ENABLED": "0",
        "PYTHONPATH": str(REPO),  # for tests.e2e.stop_in_record
    }
    return subprocess.Popen(
        [*command, *args, "--name", name, "--address", ray_address, *extra],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _check_stopped(client, proc, out, name, code):
    """What a Ctrl-C (130) or SIGTERM (143) leaves: the resume command, no traceback and no
    Ray dump, the sweep's run KILLED and interrupted, and no run at all left RUNNING."""
    assert proc.returncode == code, out
    assert "Traceback" not in out and "SIGTERM received" not in out, out
    assert "Resume with:" in out and f"--name {name}" in out, out
    assert out.rstrip().endswith("--resume"), out
    exp = client.get_experiment_by_name("glove_grid")
    parent = client.search_runs([exp.experiment_id], "tags.`tactile_tune.role` = 'sweep'")[0]
    assert parent.info.status == "KILLED", out
    assert parent.data.tags["tactile_tune.state"] == "interrupted"
    running = [r.info.run_name for r in client.search_runs([exp.experiment_id]) if r.info.status == "RUNNING"]
    assert not running, (running, out)


def _check_exactly_once(tmp_path, name, total, before):
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp = client.get_experiment_by_name("glove_grid")
    runs = client.search_runs([exp.experiment_id])
    parents = [r for r in runs if r.data.tags["tactile_tune.role"] == "sweep"]
    kids = [r for r in runs if r.data.tags["tactile_tune.role"] == "trial"]
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    assert parents[0].data.tags["tactile_tune.coverage"] == f"{total} of {total} trials"
    keys = Counter(k.data.tags["tactile_tune.trial_key"] for k in kids)
    assert len(keys) == total and set(keys.values()) == {1}  # one child per trial
    for k in kids:
        assert k.info.status == "FINISHED"
        # The record step ran to its end: a run that only looks finished has neither.
        assert k.data.tags.get("tactile_tune.outcome") == "completed", k.info.run_name
        assert k.data.tags.get("tactile_tune.artifacts") == "logged", k.info.run_name
        # Every epoch reports train_loss and val; the eight metrics come at the epoch a study reads.
        for metric, want in (
            ("train_loss", [1, 2, 3]),
            ("val_top1", [1, 2, 3]),
            ("test_top1", [3]),
            ("val_cluster_top1", [3]),
        ):
            steps = [m.step for m in client.get_metric_history(k.info.run_id, metric)]
            assert sorted(steps) == want, (k.info.run_name, metric, steps)
        if k.info.run_id in before:  # finished before the interruption: not rerun
            assert k.info.end_time == before[k.info.run_id]
        models = client.search_logged_models([exp.experiment_id], filter_string=f"source_run_id = '{k.info.run_id}'")
        assert len(models) == 1 and str(models[0].status) == "READY"
        assert [o.model_id for o in k.outputs.model_outputs] == [models[0].model_id]  # linked once


def _finished_end_times(tmp_path):
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp = client.get_experiment_by_name("glove_grid")
    return {
        r.info.run_id: r.info.end_time
        for r in client.search_runs(
            [exp.experiment_id], "tags.`tactile_tune.role` = 'trial' and attributes.status = 'FINISHED'"
        )
    }


def test_interrupted_at_every_point_the_sweep_resumes_exactly_once(tmp_path, ray_address, data_cache):
    """One sweep, stopped at three points and resumed after each: by Ctrl-C before any trial
    started (its Ray Tune state then cut short), by SIGKILL with trials finished and one
    mid-way, by SIGTERM (a scheduler's stop) with another finished since and one mid-way.
    Then every trial has one child run, each epoch once, and nothing finished ran again.
    (The stop during the last trial is a test of its own, below.)"""
    (tmp_path / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    (tmp_path / "notes.txt").write_text("the user's own")
    db, name = tmp_path / "mlflow.db", "faults"
    client = MlflowClient(f"sqlite:///{db}")
    before: dict = {}
    marked = tmp_path / "ray_results" / name / ".tactile-tune-sweep"
    for i, sig in enumerate((signal.SIGINT, signal.SIGKILL, signal.SIGTERM)):
        extra = ("--resume",) if i else ()
        fin0 = sweep_progress(db)[0]  # what the earlier runs finished: this one must add to it
        points = {
            # the state folder marked too, so that the tuner.pkl cut short below is in a folder of ours
            signal.SIGINT: lambda fin, started, parent: parent and started == 0 and marked.exists(),
            signal.SIGKILL: lambda fin, started, parent: fin >= 1 and started > fin,
            signal.SIGTERM: lambda fin, started, parent, fin0=fin0: fin > fin0 and started > fin,
        }
        proc = _start(tmp_path, ray_address, name, *extra)
        out = interrupt_when(proc, db, sig, points[sig], timeout=600)
        assert "Traceback" not in out, out
        assert "Failed to fetch metrics" not in out, out  # Ray's warning per trial never started
        if sig != signal.SIGKILL:
            _check_stopped(client, proc, out, name, 128 + sig)
        if i == 0:  # as if the Ctrl-C had come while Ray Tune wrote its state: cut short
            state = tmp_path / "ray_results" / name / "tuner.pkl"
            state.parent.mkdir(parents=True, exist_ok=True)
            state.write_bytes(state.read_bytes()[: state.stat().st_size // 2] if state.exists() else b"")
        ended = _finished_end_times(tmp_path)
        assert all(ended.get(run_id) == t for run_id, t in before.items())  # finished stay as they were
        before = ended
    assert len(before) >= 2  # the SIGTERM came with two finished (more, if others won the race)
    again = _start(tmp_path, ray_address, name, "--resume")
    text = again.communicate(timeout=300)[0]
    assert again.returncode == 0, text
    assert "4 of 4 trials finished" in text
    assert "Failed to fetch metrics" not in text, text
    _check_exactly_once(tmp_path, name, 4, before)
    # Nothing outside the sweep's own files was touched.
    assert (tmp_path / "notes.txt").read_text() == "the user's own"
    assert {p.name for p in tmp_path.iterdir()} <= {".tactile_tune", "notes.txt", "mlflow.db", "mlruns", "ray_results"}


def test_ctrl_c_during_the_last_trial_leaves_no_run_running(tmp_path, ray_address, data_cache):
    """Ctrl-C with three trials finished and the last one mid-way, as the writer logs the third
    one's model (a run was once now and then left RUNNING here). Run alone 20 times in a
    row under load for that issue; see docs/bad_input.md."""
    (tmp_path / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    db, name = tmp_path / "mlflow.db", "last"
    proc = _start(tmp_path, ray_address, name)
    point = lambda fin, started, parent: fin == 3 and started == 4  # noqa: E731
    out = interrupt_when(proc, db, signal.SIGINT, point, timeout=600)
    _check_stopped(MlflowClient(f"sqlite:///{db}"), proc, out, name, 130)
    assert ("Interrupted: 3 of 4" in out) or ("Interrupted: 4 of 4" in out), out  # the last may win the race


def test_a_stop_inside_the_record_step_resumes_to_every_trial_once(tmp_path, ray_address, data_cache):
    """The driver killed inside a trial's record step, after its model was logged and before
    its run was tagged and ended (once every later --resume then failed on the store's
    unique key, or skipped a run that only looked finished). The resume records every trial
    once, the stopped one's model logged once."""
    (tmp_path / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    db, name = tmp_path / "mlflow.db", "record"
    proc = _start(tmp_path, ray_address, name, command=(sys.executable, "-m", "tests.e2e.stop_in_record"))
    out = proc.communicate(timeout=300)[0]
    assert proc.returncode == -signal.SIGKILL, out
    client = MlflowClient(f"sqlite:///{db}")
    exp = client.get_experiment_by_name("glove_grid")
    ready = [m for m in client.search_logged_models([exp.experiment_id]) if str(m.status) == "READY"]
    assert len(ready) == 1, out  # the stop came right after the first model
    stopped = client.get_run(ready[0].source_run_id)
    assert stopped.info.status == "RUNNING" and "tactile_tune.artifacts" not in stopped.data.tags

    again = _start(tmp_path, ray_address, name, "--resume")
    text = again.communicate(timeout=300)[0]
    assert again.returncode == 0, text
    assert "4 of 4 trials finished" in text and "UNIQUE" not in text, text
    _check_exactly_once(tmp_path, name, 4, {})


def test_no_password_in_ray_tunes_state(tmp_path, ray_address, data_cache):
    """tuner.pkl (Ray Tune's pickled experiment, the callbacks in it) is written to the storage
    folder for anyone who can read it: the tracking server's password is not in it."""
    (tmp_path / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    port = free_port()
    server = mlflow_server(tmp_path, port)
    try:
        uri = f"http://alice:s3cret-pw@127.0.0.1:{port}"
        proc = _start(tmp_path, ray_address, "creds", "--tracking-uri", uri)
        out = interrupt_when(
            proc, tmp_path / "server.db", signal.SIGINT, lambda fin, started, parent: started >= 1, timeout=600
        )
        assert proc.returncode == 130, out
        state = (tmp_path / "ray_results" / "creds" / "tuner.pkl").read_bytes()
        assert len(state) > 1000 and b"127.0.0.1:%d" % port in state  # the store is named in it ...
        assert b"s3cret" not in state  # ... without its password
        assert "s3cret" not in out and "alice:***@" in out, out  # the resume line hides it too
    finally:
        stop_server(server)


def test_resume_records_what_ray_finished_but_mlflow_missed(cli, ray_address, tmp_path):
    """A driver killed with writes still queued, or a long tracking outage, leaves a trial
    finished in Ray's state but missing from MLflow; --resume writes it from Ray's record."""
    args = ["run", "glove_grid", "--profile", "smoke", "--study", "lr", "--set", "epochs=2", "--name", "lost"]
    assert cli(*args).exit_code == 0
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp = client.get_experiment_by_name("glove_grid")
    kids = client.search_runs([exp.experiment_id], "tags.`tactile_tune.role` = 'trial'")
    lost = next(k for k in kids if k.data.tags["tactile_tune.trial_key"].endswith("lr=0.01/repeat=0"))
    client.delete_run(lost.info.run_id)  # everything of this trial gone from the record

    result = cli(*args, "--resume")
    assert result.exit_code == 0, result.output
    assert "recorded 1 trial(s) Ray Tune had finished but MLflow had missed" in result.output
    kids = client.search_runs([exp.experiment_id], "tags.`tactile_tune.role` = 'trial'")
    assert sorted(k.data.tags["tactile_tune.trial_key"] for k in kids) == [
        "glove_grid/lr/lr=0.01/repeat=0",
        "glove_grid/lr/lr=0.1/repeat=0",
    ]
    back = next(k for k in kids if k.data.tags["tactile_tune.trial_key"].endswith("lr=0.01/repeat=0"))
    assert back.info.run_id != lost.info.run_id and back.info.status == "FINISHED"
    for metric, want in (("train_loss", [1, 2]), ("val_top1", [1, 2]), ("test_top1", [2]), ("val_cluster_top3", [2])):
        assert [m.step for m in client.get_metric_history(back.info.run_id, metric)] == want
    assert back.data.metrics["test_top1"] == lost.data.metrics["test_top1"]  # the same result
    models = client.search_logged_models([exp.experiment_id], filter_string=f"source_run_id = '{back.info.run_id}'")
    assert len(models) == 1
    assert "kmeans" in {a.path for a in client.list_artifacts(back.info.run_id)}
    parent = client.search_runs([exp.experiment_id], "tags.`tactile_tune.role` = 'sweep'")[0]
    assert parent.data.tags["tactile_tune.coverage"] == "2 of 2 trials"
