"""Interrupted sweeps resume exactly once: real processes, real SIGKILL and SIGINT."""

import os
import signal
import subprocess
import sys
from collections import Counter

from mlflow.tracking import MlflowClient

from tests.e2e.helpers import interrupt_when

ARGS = ["run", "glove_grid", "--profile", "smoke", "--study", "lr", "--set", "repeats=2", "--set", "epochs=3"]


def _start(tmp_path, ray_address, name, *extra):
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true", "RAY_USAGE_STATS_ENABLED": "0"}
    return subprocess.Popen(
        [sys.executable, "-m", "tactile_tune.cli", *ARGS, "--name", name, "--address", ray_address, *extra],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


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
        assert len(models) == 1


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
    mid-way, by Ctrl-C during the last trial. Then every trial has one child run, each epoch
    once, and nothing finished ran again."""
    (tmp_path / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    (tmp_path / "notes.txt").write_text("the user's own")
    db, name = tmp_path / "mlflow.db", "faults"
    client = MlflowClient(f"sqlite:///{db}")
    points = [
        (signal.SIGINT, lambda fin, started, parent: parent and started == 0),
        (signal.SIGKILL, lambda fin, started, parent: fin >= 1 and started > fin),
        (signal.SIGINT, lambda fin, started, parent: fin == 3 and started == 4),
    ]
    before: dict = {}
    for i, (sig, point) in enumerate(points):
        extra = ("--resume",) if i else ()
        out = interrupt_when(_start(tmp_path, ray_address, name, *extra), db, sig, point)
        assert "Traceback" not in out, out
        if sig == signal.SIGINT:
            assert "Resume with:" in out and f"--name {name}" in out, out
            assert out.rstrip().endswith("--resume"), out
            exp = client.get_experiment_by_name("glove_grid")
            parent = client.search_runs([exp.experiment_id], "tags.`tactile_tune.role` = 'sweep'")[0]
            assert parent.info.status == "KILLED", out
            assert parent.data.tags["tactile_tune.state"] == "interrupted"
            assert not [r for r in client.search_runs([exp.experiment_id]) if r.info.status == "RUNNING"]
        if i == 0:  # as if the Ctrl-C had come while Ray Tune wrote its state: cut short
            state = tmp_path / "ray_results" / name / "tuner.pkl"
            state.parent.mkdir(parents=True, exist_ok=True)
            state.write_bytes(state.read_bytes()[: state.stat().st_size // 2] if state.exists() else b"")
        ended = _finished_end_times(tmp_path)
        assert all(ended.get(run_id) == t for run_id, t in before.items())  # finished stay as they were
        before = ended
    assert len(before) >= 3  # the last stop came with three finished (four, if the last won the race)
    again = _start(tmp_path, ray_address, name, "--resume")
    text = again.communicate(timeout=300)[0]
    assert again.returncode == 0, text
    assert "4 of 4 trials finished" in text
    _check_exactly_once(tmp_path, name, 4, before)
    # Nothing outside the sweep's own files was touched.
    assert (tmp_path / "notes.txt").read_text() == "the user's own"
    assert {p.name for p in tmp_path.iterdir()} <= {".tactile_tune", "notes.txt", "mlflow.db", "mlruns", "ray_results"}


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
