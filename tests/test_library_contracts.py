"""The private parts of Ray, MLflow, torch and CPython the package leans on, each for a reason
given where it is used. Each test fails loudly when an upgrade moves or drops one, rather than
the package going quietly wrong (a logger name that matches nothing silences nothing)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys

import pytest


@pytest.mark.parametrize(
    "module",
    [
        "ray.tune.analysis.experiment_analysis",  # orchestrator/sweep.py: quiet per-trial warnings
        "ray._private.authentication.authentication_token_setup",  # orchestrator/ray_session.py
        "ray.train._internal.storage",  # tactile_tune/__init__.py: per-checkpoint INFO lines
        "mlflow.store.db.utils",  # tactile_tune/__init__.py: per-start schema INFO lines
    ],
)
def test_each_logger_the_package_quiets_is_a_module_of_the_library(module):
    assert importlib.util.find_spec(module) is not None, f"{module} is gone: its logger quiets nothing"


def test_a_restored_tuner_s_callbacks_can_be_rebound(tmp_path):
    # orchestrator/sweep.py: Tuner.restore takes no RunConfig, and the pickled callbacks would
    # write with the old session's store settings.
    from ray import tune

    tuner = tune.Tuner(lambda config: None, run_config=tune.RunConfig(storage_path=str(tmp_path)))
    run_config = tuner._local_tuner.get_run_config()
    assert isinstance(run_config, tune.RunConfig)
    run_config.callbacks = ["rebound"]
    assert tuner._local_tuner.get_run_config().callbacks == ["rebound"]


def test_mlflow_s_tracking_uri_can_be_set_for_a_block():
    # tracking/registry.py: the model registry resolves a models:/ source through the global URI.
    import mlflow
    from mlflow.tracking._tracking_service.utils import _use_tracking_uri

    before = mlflow.get_tracking_uri()
    with _use_tracking_uri("sqlite:////nonexistent/contract.db"):
        assert mlflow.get_tracking_uri() == "sqlite:////nonexistent/contract.db"
    assert mlflow.get_tracking_uri() == before


def test_cpython_runs_the_exit_handlers_on_request():
    # cli.py: os._exit skips the interpreter's teardown, so the handlers are run first.  In a
    # process of its own: here it would run this session's handlers too (Ray's shutdown).
    code = "import atexit, os; atexit.register(print, 'ran'); atexit._run_exitfuncs(); os._exit(0)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert (out.returncode, out.stdout) == (0, "ran\n")


def test_a_tensor_s_version_counts_its_in_place_changes():
    # methods/base.py: a memoised digest is valid while the tensor's version is unchanged.
    import torch

    x = torch.zeros(3)
    v = x._version
    x.add_(1)
    assert x._version > v
    y = x + 1  # a new tensor: x is untouched
    assert x._version == v + 1 and y._version == 0
