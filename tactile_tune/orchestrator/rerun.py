"""``tactile-tune rerun RUN_ID``: one recorded trial again, from its record alone.

The child run holds its whole trial config (tag ``tactile_tune.config``) and
its parent the plan's data options (``tactile_tune.options``), profile and data
source.  The trial runs once more on a local Ray instance, outside any sweep
(nothing is written to MLflow), and its final metrics are compared with the
recorded ones.  On the CPU, with the seed and one thread per trial, training is
deterministic, so the default tolerance is tight; on a GPU, pass a looser one.
"""

from __future__ import annotations

import json
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

from tactile_tune.errors import InputError
from tactile_tune.search_spaces.base import SweepPlan, TrialSpec, typed
from tactile_tune.tracking.record import open_store
from tactile_tune.tracking.store import TAG, redact


@dataclass
class Rerun:
    run_name: str
    rows: list[tuple[str, float, float]]  # metric, recorded, rerun
    tolerance: float

    @property
    def reproduced(self) -> bool:
        return bool(self.rows) and all(abs(a - b) <= self.tolerance for _, a, b in self.rows)


def rerun(run_id: str, tracking_uri: str | None, data: Path | None, tolerance: float,
          cache_dir: Path) -> Rerun:
    from mlflow.exceptions import MlflowException

    from tactile_tune.orchestrator.spaces import get_space

    uri, client = open_store(tracking_uri)
    try:
        run = client.get_run(run_id)
    except MlflowException:
        raise InputError(f"no run {run_id!r} in {redact(uri)}") from None
    tags = run.data.tags
    if tags.get(f"{TAG}role") != "trial" or f"{TAG}config" not in tags:
        raise InputError(f"run {run_id} is not a tactile-tune trial with a recorded config")
    parent = client.get_run(tags["mlflow.parentRunId"]).data.tags
    source = parent.get(f"{TAG}data", "synthetic")
    if source != "synthetic" and data is None:
        raise InputError(f"run {run_id} was trained on {source}: pass --data /path/to/{source}")
    if data is not None and not data.is_file():
        raise InputError(f"data file {data} does not exist")
    space_name = parent.get(f"{TAG}space", "glove_grid")
    spec = _recorded_config(run_id, tags[f"{TAG}config"], space_name)
    try:
        options = json.loads(parent.get(f"{TAG}options", "{}"))
    except ValueError:
        raise InputError(f"the sweep of run {run_id} has a damaged options tag ({TAG}options)") from None
    if "n_values" in options:
        options["n_values"] = [spec["n_frames"]]
    space = get_space(space_name)
    plan = SweepPlan(space.name, spec["study"], parent.get(f"{TAG}profile", "quick"),
                     [TrialSpec(spec["key"], spec["study"], spec["repeat"], spec["run_name"], spec)],
                     description=f"rerun of {run_id}", options=options)
    prepared = space.prepare(plan, data, cache_dir)
    final = _run_once(prepared, spec)
    recorded = run.data.metrics
    rows = [(m, recorded[m], float(final[m])) for m in sorted(recorded)
            if m in final and m != "epoch_seconds" and isinstance(final[m], (int, float))
            and not isinstance(final[m], bool) and math.isfinite(float(final[m])) and not m.startswith("time")]
    return Rerun(run.info.run_name, rows, tolerance)


# What every recorded trial holds, and what each space's trainable reads without a default.
IDENTITY = {"key": str, "study": str, "run_name": str, "repeat": int, "seed": int}
REQUIRED = {
    "glove_grid": ("arch", "lr", "epochs", "batch_size", "dropout", "n_frames", "lr_period"),
    "nshot": ("knowledge_lr", "l2", "feature_dim", "finetune_steps", "nk_epochs", "split", "shots", "runs"),
}


def _recorded_config(run_id: str, text: str, space_name: str) -> dict:
    """The trial config of the run's tag, checked as ``--set`` values are (type and range):
    a damaged or hand-edited tag is refused here, naming the key, before Ray starts."""
    try:
        spec = json.loads(text)
    except ValueError:
        raise InputError(f"run {run_id}'s recorded config ({TAG}config) is not valid JSON") from None
    if space_name == "glove_grid" and isinstance(spec, dict) and _is(spec.get("protocol", 1), int):
        _check_protocol(run_id, spec)  # an older protocol's trial: that is the reason, not its keys
    try:
        _check_config(spec, space_name)
    except InputError as e:
        raise InputError(f"run {run_id}'s recorded config ({TAG}config) is damaged: {e}") from None
    return spec


def _check_config(spec, space_name: str) -> None:
    from tactile_tune.search_spaces import glove_grid, nshot

    if not isinstance(spec, dict):
        raise InputError("it is not a JSON object")
    missing = [k for k in (*IDENTITY, *REQUIRED.get(space_name, ())) if k not in spec]
    if missing:
        raise InputError(f"key {missing[0]!r} is missing")
    settable = {"glove_grid": glove_grid.SETTABLE, "nshot": nshot.SETTABLE}.get(space_name, {})
    kinds = {**IDENTITY, **{k: kind for k, (kind, *_) in settable.items()}, "protocol": int}
    for key, kind in kinds.items():
        if key in spec and not _is(spec[key], kind):
            raise InputError(f"{key}={spec[key]!r} is not {kind.__name__}")
    given = {k: str(spec[k]) for k in settable if k in spec}
    if space_name == "glove_grid":
        glove_grid.parse_overrides(given)  # the same checks as --set: ranges, known names
    elif space_name == "nshot":
        for key, raw in given.items():
            kind, lo, hi, lo_open = settable[key]
            if kind is not str:
                typed(key, raw, kind, lo, hi, lo_open)
        if given.get("precision", "fp32") not in nshot.NSHOT_PRECISIONS:
            raise InputError(f"unknown precision {given['precision']!r}; known: {', '.join(nshot.NSHOT_PRECISIONS)}")


def _is(value, kind: type) -> bool:
    """JSON's spelling of ``kind``: no bools for numbers, and an int is a float too."""
    if isinstance(value, bool):
        return False
    return isinstance(value, (int, float)) if kind is float else isinstance(value, kind)


# What each glove protocol version changed, for the refusal to name.
GLOVE_PROTOCOL_CHANGES = {
    2: "ResNet18/ResNet50 with the paper's 7x7/2 stem, STAG's K-means step (one global scale, "
       "n_init 50) and random frames without replacement",
}


def _check_protocol(run_id: str, spec: dict) -> None:
    """A trial recorded under another glove protocol would train a different network or score
    other frames: refuse, naming the change, rather than compare the two."""
    from tactile_tune.search_spaces.glove_grid import PROTOCOL

    recorded = int(spec.get("protocol", 1))
    if recorded != PROTOCOL:
        change = GLOVE_PROTOCOL_CHANGES.get(max(recorded, PROTOCOL), "")
        raise InputError(f"run {run_id} was recorded under glove protocol {recorded}; this version runs "
                         f"protocol {PROTOCOL} ({change}), so it cannot reproduce that trial")


def _run_once(prepared, spec: dict) -> dict:
    from ray import tune

    from tactile_tune.orchestrator.ray_session import connect

    connect(None)
    trainable = tune.with_resources(tune.with_parameters(prepared.trainable, **prepared.params), {"cpu": 1})
    with tempfile.TemporaryDirectory(prefix="tactile-tune-rerun-") as d:
        tuner = tune.Tuner(trainable, param_space={"trial": spec},
                           run_config=tune.RunConfig(name="rerun", storage_path=d, verbose=0))
        result = tuner.fit()[0]
        if result.error is not None:
            raise InputError(f"the rerun failed: {str(result.error).splitlines()[-1][:200]}")
        return dict(result.metrics)
