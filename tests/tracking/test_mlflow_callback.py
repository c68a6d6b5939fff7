"""The single-writer callback against a real sqlite store; Ray's Trial objects are stand-ins."""

import hashlib
import json
import threading
from types import SimpleNamespace

from mlflow.tracking import MlflowClient

from tactile_tune.tracking.datasets import describe
from tactile_tune.tracking.mlflow_callback import MlflowSweepLogger
from tactile_tune.tracking.store import experiment_id


def _trial(tid, key, tmp_path, error=None):
    err = None
    if error:
        err = tmp_path / f"{tid}.txt"
        err.write_text(f"Traceback (most recent call last):\n  ...\n{error}\n")
    return SimpleNamespace(
        trial_id=tid,
        checkpoint=None,
        error_file=str(err) if err else None,
        config={"trial": {"key": key, "study": "lr", "repeat": 0, "run_name": key, "lr": 0.1}},
    )


def _logger(tmp_path):
    uri = f"sqlite:///{tmp_path / 'm.db'}"
    client = MlflowClient(uri)
    exp = experiment_id(client, "glove_grid")
    parent = client.create_run(exp, run_name="sweep").info.run_id
    log = MlflowSweepLogger(uri, exp, parent, {"tactile_tune.data": "synthetic"})
    log.setup()
    return log, client, exp, parent


def test_outcomes_are_told_apart_and_epochs_logged_once(tmp_path):
    log, client, exp, parent = _logger(tmp_path)
    ok, div, bad = (
        _trial("a", "k/a", tmp_path),
        _trial("b", "k/b", tmp_path),
        _trial("c", "k/c", tmp_path, error="RuntimeError: boom"),
    )
    for t in (ok, div, bad):
        log.on_trial_start(0, [], t)
    for step in (1, 2, 2, 1):  # a replayed epoch after a restore is not logged twice
        log.on_trial_result(0, [], ok, {"epoch": step, "train_loss": 1.0 / step, "test_top1": 0.5})
    log.on_trial_result(0, [], div, {"epoch": 1, "train_loss": float("nan"), "diverged": 1.0})
    for t in (ok, div):
        log.on_trial_complete(0, [], t)
    log.on_trial_error(0, [], bad)
    log.flush()

    runs = {
        r.data.tags["tactile_tune.trial_key"]: r
        for r in client.search_runs([exp], f"tags.`mlflow.parentRunId` = '{parent}'")
    }
    assert set(runs) == {"k/a", "k/b", "k/c"}
    assert [m.step for m in client.get_metric_history(runs["k/a"].info.run_id, "train_loss")] == [1, 2]
    assert runs["k/a"].data.tags["tactile_tune.outcome"] == "completed"
    assert runs["k/b"].info.status == "FINISHED"
    assert runs["k/b"].data.tags["tactile_tune.outcome"] == "diverged"
    assert "train_loss" not in runs["k/b"].data.metrics  # NaN is not written as a number
    assert runs["k/c"].info.status == "FAILED"
    assert runs["k/c"].data.tags["tactile_tune.outcome"] == "crashed"
    assert runs["k/c"].data.tags["tactile_tune.error"] == "RuntimeError: boom"
    assert log.failed == {"k/c": "RuntimeError: boom"}
    assert runs["k/a"].data.params["lr"] == "0.1"


def test_a_restored_logger_reuses_child_runs_by_key(tmp_path):
    log, client, exp, parent = _logger(tmp_path)
    t = _trial("a", "k/a", tmp_path)
    log.on_trial_start(0, [], t)
    log.on_trial_result(0, [], t, {"epoch": 1, "train_loss": 1.0})
    log.flush()
    # A new session (after kill -9): same parent, a new Ray trial id for the same key.
    again = MlflowSweepLogger(log.uri, exp, parent, {})
    again.setup()
    t2 = _trial("z", "k/a", tmp_path)
    again.on_trial_start(0, [], t2)
    for step in (1, 2):
        again.on_trial_result(0, [], t2, {"epoch": step, "train_loss": 0.5})
    again.on_trial_complete(0, [], t2)
    again.flush()
    kids = client.search_runs([exp], f"tags.`mlflow.parentRunId` = '{parent}'")
    assert len(kids) == 1
    steps = [m.step for m in client.get_metric_history(kids[0].info.run_id, "train_loss")]
    assert steps == [1, 2]
    assert kids[0].info.status == "FINISHED" and kids[0].data.tags["tactile_tune.trial_id"] == "z"


def test_a_resumed_trial_first_writes_epochs_ray_had_but_mlflow_missed(tmp_path):
    """Killed with epochs 2 and 3 reported to Ray but still queued for MLflow, the trial is
    restored from its epoch-3 checkpoint and reports nothing more: Ray's record fills the gap."""
    log, client, exp, parent = _logger(tmp_path)
    t = _trial("a", "k/a", tmp_path)
    log.on_trial_start(0, [], t)
    log.on_trial_result(0, [], t, {"epoch": 1, "train_loss": 1.0, "time_this_iter_s": 2.0})
    log.flush()
    trial_dir = tmp_path / "trial_a"
    trial_dir.mkdir()
    rows = [
        {
            "epoch": e,
            "train_loss": 1.0 / e,
            "time_this_iter_s": 2.0 + e,
            "training_iteration": e,
            "config": {"trial": {"key": "k/a"}},
        }
        for e in (1, 2, 3)
    ]
    (trial_dir / "result.json").write_text(
        "".join(json.dumps(r) + "\n" for r in rows) + '{"epoch": 4, "train_lo'
    )  # cut by the kill

    again = MlflowSweepLogger(log.uri, exp, parent, {})
    again.setup()
    t2 = SimpleNamespace(
        **vars(_trial("z", "k/a", tmp_path)), local_path=str(trial_dir), path=str(tmp_path / "nowhere")
    )
    again.on_trial_start(0, [], t2)
    again.on_trial_complete(0, [], t2)
    again.flush()
    run_id = client.search_runs([exp], f"tags.`mlflow.parentRunId` = '{parent}'")[0].info.run_id
    hist = client.get_metric_history(run_id, "train_loss")
    assert sorted((m.step, m.value) for m in hist) == [(1, 1.0), (2, 0.5), (3, 1.0 / 3)]
    secs = {m.step: m.value for m in client.get_metric_history(run_id, "epoch_seconds")}
    assert secs == {1: 2.0, 2: 4.0, 3: 5.0}  # Ray's own timing, not a replay's
    assert client.get_run(run_id).info.status == "FINISHED"


def test_a_trial_that_reports_once_is_completed_whatever_its_epochs_knob(tmp_path):
    """An nshot search trial reports at step 1; NK's ``epochs`` knob must not make it 'stopped'."""
    log, client, exp, parent = _logger(tmp_path)
    once, short = _trial("a", "k/once", tmp_path), _trial("b", "k/short", tmp_path)
    once.config["trial"].update({"epochs": 4, "last_step": 1})
    short.config["trial"].update({"epochs": 4})  # the control: a glove trial ended at epoch 1 of 4
    for t in (once, short):
        log.on_trial_start(0, [], t)
        log.on_trial_result(0, [], t, {"epoch": 1, "val_acc": 0.5})
        log.on_trial_complete(0, [], t)
    log.flush()
    runs = {
        r.data.tags["tactile_tune.trial_key"]: r
        for r in client.search_runs([exp], f"tags.`mlflow.parentRunId` = '{parent}'")
    }
    assert runs["k/once"].data.tags["tactile_tune.outcome"] == "completed"
    assert runs["k/short"].data.tags["tactile_tune.outcome"] == "stopped"


def test_reconcile_skips_trials_that_never_started(tmp_path):
    """After a Ctrl-C, Ray's results hold config=None for trials that had not started."""
    log, client, exp, parent = _logger(tmp_path)
    log.terminated = set()
    never = SimpleNamespace(config=None, metrics={}, error=None, metrics_dataframe=None, checkpoint=None)
    assert log.reconcile([never]) == []


def test_trials_stopped_by_ctrl_c_are_not_taken_as_finished(tmp_path):
    """Ray calls every trial it stops at the experiment's end TERMINATED; only those that
    completed (or were restored finished) may be reconciled as done."""
    log, client, exp, parent = _logger(tmp_path)
    done, cut, restored = (_trial("a", "k/a", tmp_path), _trial("b", "k/b", tmp_path), _trial("c", "k/c", tmp_path))
    for t in (done, cut):
        log.on_trial_start(0, [], t)
    log.on_trial_result(0, [], cut, {"epoch": 1, "train_loss": 1.0})
    log.on_trial_complete(0, [], done)
    for t in (done, cut, restored):
        t.status = "TERMINATED"
    log.on_experiment_end([done, cut, restored])
    assert log.terminated == {"k/a", "k/c"}


def test_a_writer_behind_catches_up_with_one_call_per_run(tmp_path):
    log, client, exp, parent = _logger(tmp_path)
    a, b = _trial("a", "k/a", tmp_path), _trial("b", "k/b", tmp_path)
    for t in (a, b):
        log.on_trial_start(0, [], t)
    calls = []
    log_batch = log.client.log_batch

    def counted(run_id, *a, **k):  # the calls that carry epochs' metrics
        if a and a[0]:
            calls.append(run_id)
        return log_batch(run_id, *a, **k)

    log.client.log_batch = counted
    gate = threading.Event()
    log._submit(gate.wait)  # the writer is busy: the next 40 results queue up behind it
    for step in range(1, 21):
        for t in (a, b):
            log.on_trial_result(0, [], t, {"epoch": step, "train_loss": 1.0 / step, "node": f"n{step}"})
    log.on_trial_complete(0, [], a)
    log.on_trial_result(0, [], b, {"epoch": 21, "train_loss": 0.01})
    gate.set()
    log.flush()
    runs = {
        r.data.tags["tactile_tune.trial_key"]: r
        for r in client.search_runs([exp], f"tags.`mlflow.parentRunId` = '{parent}'")
    }
    for key, last in (("k/a", 20), ("k/b", 21)):
        hist = client.get_metric_history(runs[key].info.run_id, "train_loss")
        assert sorted(m.step for m in hist) == list(range(1, last + 1))
        assert runs[key].data.tags["tactile_tune.node"] == "n20"  # the latest tag value
    assert runs["k/a"].info.status == "FINISHED"
    # 41 reported epochs in 2 calls: a's 20 before a's completion, and b's 21 (b's writes do
    # not wait for a's completion).
    assert sorted(calls) == sorted({runs["k/a"].info.run_id, runs["k/b"].info.run_id})


def test_a_searched_trials_params_and_config_tag_are_the_recorded_ones(tmp_path):
    # Recorded by the code before the params were read through TrialConfig: every config key but
    # run_name as a param, and the whole completed spec as the config tag's JSON.
    from tactile_tune.search_spaces.glove_grid import search_plan

    log, client, exp, parent = _logger(tmp_path)
    base = search_plan("smoke", {}, 1, 4, "tpe", "fifo").search.base
    cfg = {**base, "lr": 0.00123456, "batch_size": 64, "dropout": 0.25, "n_frames": 2}
    trial = SimpleNamespace(trial_id="abc123", checkpoint=None, error_file=None, config={"trial": cfg})
    log.on_trial_start(0, [], trial)
    log.flush()
    run = client.get_run(log.by_key["glove_grid/search/abc123"])
    assert run.info.run_name == "resnet10_v1 batch_size=64 dropout=0.25 lr=0.00123 n_frames=2"
    assert run.data.params == {
        "arch": "resnet10_v1",
        "lr": "0.00123456",
        "epochs": "1",
        "batch_size": "64",
        "dropout": "0.25",
        "n_frames": "2",
        "lr_period": "1000.0",
        "precision": "auto",
        "protocol": "2",
        "study": "search",
        "space": "glove_grid",
        "searched": "batch_size,dropout,lr,n_frames",
        "samples_per_epoch": "54",
        "threads": "1",
        "read_at": "1",
        "key": "glove_grid/search/abc123",
        "value": "batch_size=64 dropout=0.25 lr=0.00123 n_frames=2",
        "seed": "234056",
        "repeat": "0",
    }
    tag = run.data.tags["tactile_tune.config"]
    assert hashlib.sha1(tag.encode()).hexdigest()[:16] == "5fd589ef9f110f14"


class _Hook:
    """An artifact hook stand-in: the callback's side of the contract (datasets, model name,
    the model id it is handed), with the network's logging replaced by finalizing the model."""

    datasets = tuple(
        describe(f"d-{part}", context, "abc123", {"synthetic": {"seed": 0}}, 10)
        for context, part in (("training", "train"), ("validation", "val"), ("test", "test"))
    )

    def __init__(self):
        self.calls = []

    def model_name(self, cfg):
        return cfg["key"].replace("/", "-")

    def __call__(self, client, run_id, cfg, ckpt_dir, model_id):
        self.calls.append((run_id, model_id))
        client.finalize_logged_model(model_id, "READY")


def test_metrics_link_to_the_logged_model_and_their_dataset(tmp_path):
    import contextlib

    import mlflow

    uri = f"sqlite:///{tmp_path / 'm.db'}"
    client = MlflowClient(uri)
    exp = experiment_id(client, "glove_grid")
    parent = client.create_run(exp, run_name="sweep").info.run_id
    hook = _Hook()
    log = MlflowSweepLogger(uri, exp, parent, {"tactile_tune.sweep": "s"}, hook)
    log.setup()
    ok, bad = _trial("a", "k/a", tmp_path), _trial("c", "k/c", tmp_path, error="RuntimeError: boom")
    ok.checkpoint = SimpleNamespace(as_directory=lambda: contextlib.nullcontext(str(tmp_path)))
    for t in (ok, bad):
        log.on_trial_start(0, [], t)
    for step in (1, 2):
        result = {"epoch": step, "train_loss": 1.0, "val_top1": 0.2 * step, "test_top1": 0.1, "lr": 0.1}
        log.on_trial_result(0, [], ok, {**result, "sys_cpu_percent": 95.0, "sys_rss_mb": 300.0})
    log.on_trial_complete(0, [], ok)
    log.on_trial_error(0, [], bad)
    log.flush()

    run = client.get_run(log.by_key["k/a"])
    model_id = run.data.tags["tactile_tune.model_id"]
    assert hook.calls == [(run.info.run_id, model_id)]
    model = client.get_logged_model(model_id)
    assert (model.name, str(model.status), model.source_run_id) == ("k-a", "READY", run.info.run_id)
    assert model.params["lr"] == "0.1" and model.tags["tactile_tune.study"] == "lr"
    assert model.tags["tactile_tune.sweep"] == "s" and model.tags["tactile_tune.repeat"] == "0"
    linked = {(m.key, m.step): m for m in model.metrics}
    assert linked[("val_top1", 2)].value == 0.4 and linked[("val_top1", 2)].dataset_name == "d-val"
    assert linked[("test_top1", 1)].dataset_digest == "abc123" and linked[("train_loss", 1)].dataset_name == "d-train"
    assert linked[("lr", 1)].dataset_name is None
    assert not any(k.startswith(("sys_", "system/")) for k, _ in linked)  # the process's, not the model's
    assert run.data.metrics["system/cpu_percent"] == 95.0 and "sys_rss_mb" not in run.data.metrics
    contexts = {d.dataset.name: [t.value for t in d.tags] for d in run.inputs.dataset_inputs}
    assert contexts == {"d-train": ["training"], "d-val": ["validation"], "d-test": ["test"]}
    crashed = client.get_run(log.by_key["k/c"]).data.tags["tactile_tune.model_id"]
    assert str(client.get_logged_model(crashed).status) == "FAILED"
    ranked = mlflow.MlflowClient(uri).search_logged_models(
        [exp], order_by=[{"field_name": "metrics.val_top1", "ascending": False}]
    )
    assert [m.model_id for m in ranked][0] == model_id

    # A new session (a resume) finds the run's model again instead of making another.
    again = MlflowSweepLogger(uri, exp, parent, {}, hook)
    again.setup()
    assert again.model_of[run.info.run_id] == model_id


def test_a_hook_without_model_names_gets_the_key_in_the_characters_mlflow_allows(tmp_path):
    # A trial key holds '/', '=' and '.', which MLflow refuses in a model name: the hook of a space
    # that names no models had every model creation fail, one write error per trial.
    def hook(client, run_id, cfg, ckpt_dir, model_id):
        client.finalize_logged_model(model_id, "READY")

    uri = f"sqlite:///{tmp_path / 'm.db'}"
    client = MlflowClient(uri)
    exp = experiment_id(client, "scratch")
    parent = client.create_run(exp, run_name="sweep").info.run_id
    log = MlflowSweepLogger(uri, exp, parent, {}, hook)
    log.setup()
    trial = _trial("a", "scale/i=0/lr=0.5", tmp_path)
    log.on_trial_start(0, [], trial)
    log.flush()
    assert log.write_errors == []
    model_id = client.get_run(log.by_key["scale/i=0/lr=0.5"]).data.tags["tactile_tune.model_id"]
    assert client.get_logged_model(model_id).name == "scale-i-0-lr-0-5"


def test_the_runs_a_stop_cut_short_are_closed_by_the_writer_that_opened_them(tmp_path):
    """Ctrl-C or SIGTERM during the trials: Ray Tune ends the experiment with trials mid-way and
    calls none of their ends. The writer closes each run it opened (KILLED), after its queued
    epochs; a completed, a failed and an earlier session's finished run keep their status."""
    log, client, exp, parent = _logger(tmp_path)
    earlier = _trial("e", "k/earlier", tmp_path)
    log.on_trial_start(0, [], earlier)
    log.on_trial_complete(0, [], earlier)
    log.flush()
    again = MlflowSweepLogger(log.uri, exp, parent, {})
    again.setup()
    done, cut, bad, skipped = (
        _trial("a", "k/a", tmp_path),
        _trial("b", "k/b", tmp_path),
        _trial("c", "k/c", tmp_path, error="RuntimeError: boom"),
        _trial("f", "k/earlier", tmp_path),
    )
    for t in (done, cut, bad, skipped):
        again.on_trial_start(0, [], t)
    again.on_trial_complete(0, [], done)
    again.on_trial_error(0, [], bad)
    again.on_trial_result(0, [], cut, {"epoch": 1, "train_loss": 1.0})
    for t in (done, cut, bad, skipped):
        t.status = "TERMINATED"
    again.on_experiment_end([done, cut, bad, skipped])
    status = {k: client.get_run(r).info.status for k, r in again.by_key.items()}
    assert status == {"k/earlier": "FINISHED", "k/a": "FINISHED", "k/b": "KILLED", "k/c": "FAILED"}
    assert [m.step for m in client.get_metric_history(again.by_key["k/b"], "train_loss")] == [1]


def test_a_reconcile_cut_short_leaves_its_run_closed(tmp_path):
    """Reconcile reopens a run Ray finished and MLflow missed; a failure or a Ctrl-C while it
    records it leaves the run KILLED for the next resume, not RUNNING."""
    import pandas as pd
    import pytest

    log, client, exp, parent = _logger(tmp_path)
    t = _trial("a", "k/a", tmp_path)
    log.on_trial_start(0, [], t)
    log.flush()
    client.set_terminated(log.by_key["k/a"], "KILLED")
    again = MlflowSweepLogger(log.uri, exp, parent, {})
    again.setup()
    again.terminated = {"k/a"}
    res = SimpleNamespace(
        config=t.config,
        metrics={"trial_id": "a"},
        error=None,
        metrics_dataframe=pd.DataFrame([{"epoch": 1, "train_loss": 1.0}]),
        checkpoint=None,
    )

    def stop(*args):
        raise KeyboardInterrupt

    again._complete = stop
    with pytest.raises(KeyboardInterrupt):
        again.reconcile([res])
    assert client.get_run(again.by_key["k/a"]).info.status == "KILLED"


def test_no_credentials_in_the_pickled_logger(tmp_path):
    """Ray Tune pickles its callbacks into tuner.pkl, a file anyone who can read the storage
    folder reads: the store's password and token stay out of it."""
    import pickle

    log, client, exp, parent = _logger(tmp_path)
    for uri in ("http://alice:s3cret-pw@127.0.0.1:5000", "https://s3cret-t0ken@mlflow.example:443/x"):
        log.uri = uri
        data = pickle.dumps(log)
        assert b"s3cret" not in data
        assert pickle.loads(data).uri.split("://")[1] in ("127.0.0.1:5000", "mlflow.example:443/x")
