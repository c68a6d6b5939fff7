"""The model registry: each network's best model of a sweep, registered under one name per
space, data set and network, with the alias ``best`` on the best version so far.

The winner is picked on validation (the space's ``val_*`` metric, the one its live view
calls best); its test figures are copied to the version's tags to be shown, never used to
choose.  The alias moves to a sweep's winner only when its validation figure beats the
version that holds it: a later, smaller sweep on the same data does not take it away, and a
sweep on other data (a synthetic smoke run beside a real-data one) registers under a name of
its own.  Registering is idempotent: a logged model already registered under the name (a
resumed sweep, a second ``_finish``) is not registered again, its version just gets the
alias.  ``docs/models.md`` shows how a user loads ``models:/NAME@best``.
"""

from __future__ import annotations

import json
import re

from mlflow.exceptions import MlflowException
from mlflow.tracking import MlflowClient
from mlflow.tracking._tracking_service.utils import _use_tracking_uri

from tactile_tune.tracking.store import TAG, children, completed

ALIAS = "best"
MODEL_TAG = f"{TAG}model_id"


def registered_name(space: str, network: str, data: str = "synthetic") -> str:
    """``tactile-tune.glove_grid.synthetic.resnet10_v1``: one registered model per space, data
    set (the sweep's data tag: ``synthetic`` or the file's name) and network."""
    safe = re.sub(r"[^A-Za-z0-9_-]+", "_", data) or "data"
    return f"tactile-tune.{space}.{safe}.{network}"


def best_models(client: MlflowClient, exp_id: str, parent_id: str, metric: str) -> dict[str, object]:
    """network -> the completed child run with the highest ``metric`` that has a READY logged model."""
    best: dict[str, object] = {}
    for run in children(client, exp_id, parent_id):
        if not completed(run) or metric not in run.data.metrics or MODEL_TAG not in run.data.tags:
            continue
        network = json.loads(run.data.tags.get(f"{TAG}config", "{}")).get("arch") or run.data.params.get("arch")
        if not network:
            continue
        held = best.get(network)
        if held is not None and run.data.metrics[metric] <= held.data.metrics[metric]:
            continue
        if str(client.get_logged_model(run.data.tags[MODEL_TAG]).status) == "READY":  # the network is in it
            best[network] = run
    return best


def register_best(client: MlflowClient, space: str, exp_id: str, parent_id: str, metric: str) -> dict[str, str]:
    """Register each network's best model of the sweep; returns name -> the version aliased ``best``."""
    if not metric.startswith("val_"):  # the registry's pick is a validation figure, or nothing
        return {}
    tags = client.get_run(parent_id).data.tags
    sweep, data = tags.get(f"{TAG}sweep", parent_id), tags.get(f"{TAG}data", "synthetic")
    out = {}
    for network, run in sorted(best_models(client, exp_id, parent_id, metric).items()):
        name = registered_name(space, network, data)
        model_id = run.data.tags[MODEL_TAG]
        try:
            client.create_registered_model(
                name, description=f"The best {network} of each tactile-tune {space} sweep (alias {ALIAS!r})."
            )
        except MlflowException as e:
            if e.error_code != "RESOURCE_ALREADY_EXISTS":
                raise
        found = [
            v
            for v in client.search_model_versions(f"name = '{name}'")
            if v.source == f"models:/{model_id}" or v.tags.get(MODEL_TAG) == model_id
        ]
        if found:
            version = found[0].version
        else:
            # MLflow's registry resolves a ``models:/`` source through the global tracking
            # URI, not this client's (its own TODO, model_registry/sqlalchemy_store.py); the
            # helper is private, checked by tests/test_library_contracts.py.
            with _use_tracking_uri(client.tracking_uri):
                version = _create_version(client, name, model_id, run, metric, sweep)
        if _beats_alias(client, name, metric, run.data.metrics[metric], version):
            client.set_registered_model_alias(name, ALIAS, version)
        out[name] = str(client.get_model_version_by_alias(name, ALIAS).version)
    return out


def _beats_alias(client: MlflowClient, name: str, metric: str, value: float, version) -> bool:
    """Whether ``version`` (with ``metric`` = ``value``) should hold the alias: nothing holds
    it yet, it holds it already, or the holder's recorded figure is lower."""
    try:
        held = client.get_model_version_by_alias(name, ALIAS)
    except MlflowException:
        return True
    if str(held.version) == str(version):
        return True
    try:
        return value > float(held.tags.get(metric, "-inf"))
    except ValueError:
        return True


def _create_version(client: MlflowClient, name: str, model_id: str, run, metric: str, sweep: str) -> str:
    test = {k: f"{v:.4f}" for k, v in run.data.metrics.items() if k.startswith("test_")}
    return client.create_model_version(
        name,
        source=f"models:/{model_id}",  # what the UI links back to the logged model
        run_id=run.info.run_id,
        model_id=model_id,
        tags={
            f"{TAG}sweep": sweep,
            f"{TAG}trial_key": run.data.tags.get(f"{TAG}trial_key", ""),
            MODEL_TAG: model_id,
            f"{TAG}selected_on": metric,
            metric: f"{run.data.metrics[metric]:.4f}",
            **test,
        },
        description=f"The best {metric} of sweep {sweep}; its test figures are shown, not used to pick it.",
    ).version
