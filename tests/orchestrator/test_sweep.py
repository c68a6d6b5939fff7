"""A sweep's storage path: through a Ray Client it must be a URI, and a local one is made absolute."""

import pytest

from tactile_tune.errors import InputError
from tactile_tune.orchestrator.sweep import _storage_path


def test_storage_through_a_ray_client_must_be_a_uri(tmp_path):
    with pytest.raises(InputError, match="with a ray:// address, give --storage as a URI"):
        _storage_path(str(tmp_path), client=True)
    assert _storage_path("s3://bucket/tactile/", client=True) == "s3://bucket/tactile"
    assert _storage_path(str(tmp_path), client=False) == str(tmp_path.resolve())


def test_finish_marks_a_child_left_running_by_a_stop_killed(tmp_path):
    """After Ray Tune returns no trial runs: a child run still RUNNING (created as Ctrl-C came)
    ends KILLED, a finished one stays FINISHED, and the sweep counts as interrupted."""
    from types import SimpleNamespace

    from mlflow.tracking import MlflowClient

    from tactile_tune.orchestrator.sweep import RunOptions, SweepContext, _finish

    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp_id = client.create_experiment("x", artifact_location=str(tmp_path / "art"))
    parent = client.create_run(exp_id, tags={"tactile_tune.role": "sweep"}).info.run_id
    kids = {}
    for key in ("k/0", "k/1"):
        tags = {"mlflow.parentRunId": parent, "tactile_tune.role": "trial", "tactile_tune.trial_key": key}
        kids[key] = client.create_run(exp_id, tags=tags).info.run_id
    client.set_terminated(kids["k/0"], "FINISHED")
    keys = [SimpleNamespace(key="k/0"), SimpleNamespace(key="k/1")]
    plan = SimpleNamespace(trials=keys, search=None, race=None, total=2, space="glove_grid")
    prepared = SimpleNamespace(summary_columns=(), summary_caption="", metric="m")
    logger = SimpleNamespace(failed={}, write_errors=[], interrupted=True)
    ctx = SweepContext(
        None,
        plan,
        prepared,
        RunOptions(publish=None, register=False),
        "x",
        "",
        "sqlite://",
        client,
        exp_id,
        parent,
        False,
    )
    out = _finish(ctx, [logger])
    assert out.interrupted and out.finished == 1
    assert client.get_run(kids["k/0"]).info.status == "FINISHED"
    assert client.get_run(kids["k/1"]).info.status == "KILLED"
    assert client.get_run(parent).info.status == "KILLED"


def test_a_registry_failure_is_a_write_error_not_a_lost_sweep(tmp_path, monkeypatch):
    """The results are recorded before the registry is asked: when it fails, the sweep still
    publishes its report, ends its parent run FINISHED and reports the failure as a write error."""
    from types import SimpleNamespace

    from mlflow.tracking import MlflowClient

    import tactile_tune.tracking.registry as registry
    from tactile_tune.orchestrator.sweep import RunOptions, SweepContext, _finish

    def broken(*args):
        raise RuntimeError("registry down")

    monkeypatch.setattr(registry, "register_best", broken)
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp_id = client.create_experiment("x", artifact_location=str(tmp_path / "art"))
    parent = client.create_run(exp_id).info.run_id
    tags = {"mlflow.parentRunId": parent, "tactile_tune.role": "trial", "tactile_tune.trial_key": "k/0"}
    client.set_terminated(client.create_run(exp_id, tags=tags).info.run_id, "FINISHED")
    plan = SimpleNamespace(trials=[SimpleNamespace(key="k/0")], search=None, race=None, total=1, space="glove_grid")
    prepared = SimpleNamespace(summary_columns=(), summary_caption="", metric="val_top1")
    logger = SimpleNamespace(failed={}, write_errors=[], interrupted=False)
    published = []
    publish = lambda *a: published.append(a) or []  # noqa: E731
    ctx = SweepContext(
        None, plan, prepared, RunOptions(publish=publish, register=True), "x", "", "u", client, exp_id, parent, False
    )
    out = _finish(ctx, [logger])
    assert out.write_errors == ["register_best: registry down"] and not out.interrupted
    assert published and client.get_run(parent).info.status == "FINISHED"
