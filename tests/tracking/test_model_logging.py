"""Logging a trained network into a child run's logged model, on a real sqlite store, and doing
it again after a stop: a resume repeats the record step, and the store's unique key on a run's
outputs must not turn the repeat into an error."""

import contextlib
from types import SimpleNamespace

import mlflow
import torch
from mlflow.entities import LoggedModelOutput
from mlflow.tracking import MlflowClient

from tactile_tune.tracking.mlflow_callback import MlflowSweepLogger
from tactile_tune.tracking.model_logging import log_torch_model, model_name
from tactile_tune.tracking.store import experiment_id

SHAPE = (2, 4)  # one sample: what the tiny network below flattens


def _net():
    torch.manual_seed(0)
    return torch.nn.Sequential(torch.nn.Flatten(), torch.nn.Linear(8, 3))


def _store(tmp_path):
    uri = f"sqlite:///{tmp_path / 'm.db'}"
    mlflow.set_tracking_uri(uri)  # log_torch_model writes through MLflow's fluent API
    client = MlflowClient(uri)
    exp = experiment_id(client, "glove_grid")
    return uri, client, exp


def _outputs(client, run_id):
    outputs = client.get_run(run_id).outputs
    return [o.model_id for o in (outputs.model_outputs if outputs else [])]


def test_model_names_keep_mlflows_characters():
    assert model_name("resnet18", "N3", "glove_grid/lr/lr=0.1/repeat=0") == "resnet18-N3-glove_grid-lr-lr-0-1-repeat-0"


def test_logging_into_the_same_model_twice_links_it_once(tmp_path):
    """The second call (a resumed record step) leaves the READY model as it is, and neither
    touches the run's status: the sweep's writer ends the run once the trial is recorded."""
    uri, client, exp = _store(tmp_path)
    run_id = client.create_run(exp).info.run_id
    client.set_terminated(run_id, "KILLED")  # e.g. closed by a Ctrl-C while the writer logged
    model_id = client.create_logged_model(exp, name="m", source_run_id=run_id).model_id
    first = log_torch_model(run_id, _net(), "m", SHAPE, model_id)
    assert first is not None and first.model_id == model_id
    assert log_torch_model(run_id, _net(), "m", SHAPE, model_id) is None
    assert _outputs(client, run_id) == [model_id]
    assert str(client.get_logged_model(model_id).status) == "READY"
    assert client.get_run(run_id).info.status == "KILLED"
    net = mlflow.pytorch.load_model(f"models:/{model_id}")
    assert net(torch.zeros(5, *SHAPE)).shape == (5, 3)


def test_a_model_stopped_mid_upload_is_uploaded_again_without_a_second_link(tmp_path):
    """MLflow links the model to the run before it uploads the network: a stop there leaves a
    linked model still PENDING, which the next call fills."""
    uri, client, exp = _store(tmp_path)
    run_id = client.create_run(exp).info.run_id
    model_id = client.create_logged_model(exp, name="m", source_run_id=run_id).model_id
    client.log_outputs(run_id, [LoggedModelOutput(model_id, step=0)])  # what the stop left
    assert str(client.get_logged_model(model_id).status) == "PENDING"
    assert log_torch_model(run_id, _net(), "m", SHAPE, model_id) is not None
    assert _outputs(client, run_id) == [model_id]
    assert str(client.get_logged_model(model_id).status) == "READY"
    assert mlflow.pytorch.load_model(f"models:/{model_id}")(torch.zeros(1, *SHAPE)).shape == (1, 3)


class _NetHook:
    """A hook that logs a real network, the way the glove and nshot hooks do (the model last)."""

    def __init__(self):
        self.calls = 0

    def model_name(self, cfg):
        return "m"

    def __call__(self, client, run_id, cfg, ckpt_dir, model_id):
        self.calls += 1
        log_torch_model(run_id, _net(), "m", SHAPE, model_id)


def _trial(tid, key, tmp_path):
    return SimpleNamespace(
        trial_id=tid,
        error_file=None,
        checkpoint=SimpleNamespace(as_directory=lambda: contextlib.nullcontext(str(tmp_path))),
        config={"trial": {"key": key, "study": "lr", "repeat": 0, "run_name": key, "lr": 0.1, "epochs": 1}},
    )


def test_a_stop_between_the_model_and_the_runs_tags_is_resumed_once(tmp_path):
    """The record step of a trial: artifacts, the model, then the tags and FINISHED. Stopped
    after the model, a resume repeats the step: the run ends FINISHED, its model READY and
    linked once, and nothing is reported as a failed write."""
    uri, client, exp = _store(tmp_path)
    parent = client.create_run(exp, run_name="sweep").info.run_id
    first = MlflowSweepLogger(uri, exp, parent, {}, _NetHook())
    first.setup()
    t = _trial("a", "k/a", tmp_path)
    first.on_trial_start(0, [], t)
    first.on_trial_result(0, [], t, {"epoch": 1, "train_loss": 1.0})
    first.flush()
    run_id = first.by_key["k/a"]
    first.hook(client, run_id, {}, tmp_path, first.model_of[run_id])  # ... and the stop came here
    assert "tactile_tune.artifacts" not in client.get_run(run_id).data.tags

    hook = _NetHook()
    again = MlflowSweepLogger(uri, exp, parent, {}, hook)
    again.setup()
    t2 = _trial("z", "k/a", tmp_path)
    again.on_trial_start(0, [], t2)
    again.on_trial_complete(0, [], t2)
    again.flush()
    assert again.write_errors == []
    run = client.get_run(run_id)
    assert run.info.status == "FINISHED" and run.data.tags["tactile_tune.artifacts"] == "logged"
    assert run.data.tags["tactile_tune.outcome"] == "completed"
    assert _outputs(client, run_id) == [first.model_of[run_id]]
    models = client.search_logged_models([exp], filter_string=f"source_run_id = '{run_id}'")
    assert [(m.model_id, str(m.status)) for m in models] == [(first.model_of[run_id], "READY")]
    assert hook.calls == 0  # a READY model linked to the run: the step's artifacts are all in


def test_a_model_created_but_not_yet_named_in_its_run_is_adopted(tmp_path):
    """A stop between creating the run's logged model and tagging the run with it: the resume
    finds the model by its source run instead of creating a second one."""
    uri, client, exp = _store(tmp_path)
    parent = client.create_run(exp, run_name="sweep").info.run_id
    first = MlflowSweepLogger(uri, exp, parent, {}, _NetHook())
    first.setup()
    first.on_trial_start(0, [], _trial("a", "k/a", tmp_path))
    run_id = first.by_key["k/a"]
    client.delete_tag(run_id, "tactile_tune.model_id")  # as if the stop came before the tag

    again = MlflowSweepLogger(uri, exp, parent, {}, _NetHook())
    again.setup()
    t2 = _trial("z", "k/a", tmp_path)
    again.on_trial_start(0, [], t2)
    again.on_trial_complete(0, [], t2)
    again.flush()
    assert again.write_errors == []
    models = client.search_logged_models([exp], filter_string=f"source_run_id = '{run_id}'")
    assert [m.model_id for m in models] == [first.model_of[run_id]]
    assert client.get_run(run_id).data.tags["tactile_tune.model_id"] == first.model_of[run_id]
    assert str(models[0].status) == "READY" and client.get_run(run_id).info.status == "FINISHED"
