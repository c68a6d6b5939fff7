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
    assert out == {name: "1", "tactile-tune.glove_grid.synthetic.resnet10_v1": "1"}
    version = client.get_model_version_by_alias(name, "best")
    assert (version.run_id, version.source) == (best18, f"models:/{model18}")
    assert version.tags["val_top1"] == "0.6000" and version.tags["test_top1"] == "0.4000"
    assert client.get_model_version_by_alias("tactile-tune.glove_grid.synthetic.resnet10_v1", "best").run_id == best10

    assert register_best(client, "glove_grid", exp, parent, "val_top1") == out  # a resume's end
    assert len(client.search_model_versions(f"name = '{name}'")) == 1
    assert register_best(client, "nshot", exp, parent, "acc_protonet_1shot") == {}  # not a validation figure


def test_the_alias_moves_only_to_a_better_model_and_other_data_has_its_own_name(tmp_path):
    client = MlflowClient(f"sqlite:///{tmp_path / 'm.db'}")
    exp = experiment_id(client, "glove_grid")
    first = client.create_run(exp, tags={"tactile_tune.sweep": "big", "tactile_tune.data": "stag.mat"}).info.run_id
    good, _ = _trial(client, exp, first, "resnet18", 0.8, 0.7)
    register_best(client, "glove_grid", exp, first, "val_top1")
    name = registered_name("glove_grid", "resnet18", "stag.mat")
    assert name == "tactile-tune.glove_grid.stag_mat.resnet18"

    worse = client.create_run(exp, tags={"tactile_tune.sweep": "small", "tactile_tune.data": "stag.mat"}).info.run_id
    _trial(client, exp, worse, "resnet18", 0.5, 0.9)
    assert register_best(client, "glove_grid", exp, worse, "val_top1") == {name: "1"}  # registered, not aliased
    assert len(client.search_model_versions(f"name = '{name}'")) == 2
    assert client.get_model_version_by_alias(name, "best").run_id == good

    better = client.create_run(exp, tags={"tactile_tune.sweep": "next", "tactile_tune.data": "stag.mat"}).info.run_id
    top, _ = _trial(client, exp, better, "resnet18", 0.9, 0.6)
    assert register_best(client, "glove_grid", exp, better, "val_top1") == {name: "3"}
    assert client.get_model_version_by_alias(name, "best").run_id == top

    synth = client.create_run(exp, tags={"tactile_tune.sweep": "smoke"}).info.run_id  # no data tag: synthetic
    _trial(client, exp, synth, "resnet18", 0.99, 0.99)
    out = register_best(client, "glove_grid", exp, synth, "val_top1")
    assert out == {"tactile-tune.glove_grid.synthetic.resnet18": "1"}
    assert client.get_model_version_by_alias(name, "best").run_id == top  # the real data's alias kept
