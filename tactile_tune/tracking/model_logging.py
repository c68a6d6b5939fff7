"""Logging a trained torch model to a child run, the same way for every space."""

from __future__ import annotations

import re

import mlflow
import numpy as np
import torch
from mlflow.entities import LoggedModelStatus

from tactile_tune.tracking.store import linked

# Explicit requirements: letting MLflow infer them costs seconds per model (docs/benchmarks.md, "Model logging").
PIP_REQUIREMENTS = [f"torch=={torch.__version__.split('+')[0]}", f"mlflow=={mlflow.__version__}"]


def model_name(*parts: str) -> str:
    """A logged model's name from its parts (network, N, trial key), in MLflow's allowed
    characters: runs of anything but letters, digits, '_' and '-' become one '-'."""
    return re.sub(r"[^A-Za-z0-9_-]+", "-", "-".join(parts)).strip("-")[:200]


def log_torch_model(
    run_id: str, model: torch.nn.Module, name: str, sample_shape: tuple[int, ...], model_id: str | None = None
):
    """``mlflow.pytorch.log_model`` in the pt2 format (it loads without pickle).

    torch.export traces the model on an input example and fixes every dimension of
    size 1 to a constant, so the example is a batch of 2 samples of ``sample_shape``:
    MLflow then exports the batch dimension as dynamic and the logged model takes any
    batch size.  ``model_id``: the logged model the sweep's writer created with the run
    (its metrics already link to it), which this fills and makes READY; None: a new one.
    Returns MLflow's ``ModelInfo``, or None where the model was logged already.

    The run is named by id (``Model.log``'s ``run_id``), not opened with
    ``mlflow.start_run``: that would mark it RUNNING and then FINISHED before the
    sweep's writer has recorded the trial's outcome, so a stop in between left a
    run that looked finished, or one a Ctrl-C had just closed open again.

    Idempotent for a ``model_id``: MLflow links the model to the run first, then
    uploads it, and linking twice breaks the store's unique key on a run's
    outputs.  A resume repeats this call: a linked model that is READY is left as
    it is; one a stop caught mid-upload is uploaded again, without a second link.
    """
    example = np.zeros((2, *sample_shape), np.float32)
    again = model_id is not None and linked(mlflow.MlflowClient(), run_id, model_id)
    if again and mlflow.MlflowClient().get_logged_model(model_id).status == LoggedModelStatus.READY:
        return None
    return mlflow.pytorch.log_model(
        model.eval(),
        name=name,
        input_example=example,
        pip_requirements=PIP_REQUIREMENTS,
        model_id=model_id,
        run_id=None if again else run_id,  # passed on to mlflow.models.Model.log
    )
