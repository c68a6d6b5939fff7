"""Registering each network's best model, against a real sqlite store with hand-made runs."""

import json

from mlflow.tracking import MlflowClient

from tactile_tune.tracking.registry import register_best, registered_name
from tactile_tune.tracking.store import experiment_id


def _trial(client, exp, parent, arch, val, test, status="READY", outcome="completed"):
    tags = {
        "mlflow.parentRunId": parent,
        "tactile_tune.role": "trial",
        "tactile_tune.trial_key": f"k/{arch}/{val}",
        "tactile_tune.config": json.dumps({"arch": arch}),
        "tactile_tune.outcome": outcome,
    }
    run = client.create_run(exp, tags=tags).info.run_id
    model = client.create_logged_model(exp, name=f"{arch}-{int(val * 100)}", source_run_id=run)
    client.finalize_logged_model(model.model_id, status)
    client.set_tag(run, "tactile_tune.model_id", model.model_id)
    client.log_metric(run, "val_top1", val)
    client.log_metric(run, "test_top1", test)
    client.set_terminated(run, "FINISHED")
    return run, model.model_id


def test_best_by_validation_per_network_once(tmp_path):
    client = MlflowClient(f"sqlite:///{tmp_path / 'm.db'}")
    exp = experiment_id(client, "glove_grid")
    parent = client.create_run(exp, tags={"tactile_tune.sweep": "s1"}).info.run_id
    _trial(client, exp, parent, "resnet18", 0.5, 0.9)  # the best test figure: not what picks
    best18, model18 = _trial(client, exp, parent, "resnet18", 0.6, 0.4)
    _trial(client, exp, parent, "resnet18", 0.9, 0.9, status="FAILED")  # no network in it
    _trial(client, exp, parent, "resnet18", 0.95, 0.9, outcome="diverged")
    best10, _ = _trial(client, exp, parent, "resnet10_v1", 0.3, 0.3)

    out = register_best(client, "glove_grid", exp, parent, "val_top1")
    name = registered_name("glove_grid", "resnet18")
    assert out == {name: "1", "tactile-tune.glove_grid.resnet10_v1": "1"}
    version = client.get_model_version_by_alias(name, "best")
    assert (version.run_id, version.source) == (best18, f"models:/{model18}")
    assert version.tags["val_top1"] == "0.6000" and version.tags["test_top1"] == "0.4000"
    assert client.get_model_version_by_alias("tactile-tune.glove_grid.resnet10_v1", "best").run_id == best10

    assert register_best(client, "glove_grid", exp, parent, "val_top1") == out  # a resume's end
    assert len(client.search_model_versions(f"name = '{name}'")) == 1
    assert register_best(client, "nshot", exp, parent, "acc_protonet_1shot") == {}  # not a validation figure
