"""Logging a trained torch model to a child run, the same way for every space."""

from __future__ import annotations

import re

import mlflow
import numpy as np
import torch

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
    Returns MLflow's ``ModelInfo``.
    """
    example = np.zeros((2, *sample_shape), np.float32)
    with mlflow.start_run(run_id=run_id):
        return mlflow.pytorch.log_model(
            model.eval(), name=name, input_example=example, pip_requirements=PIP_REQUIREMENTS, model_id=model_id
        )
