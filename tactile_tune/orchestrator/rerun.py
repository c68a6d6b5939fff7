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
from tactile_tune.search_spaces.base import SweepPlan, TrialSpec
from tactile_tune.tracking.record import open_store
from tactile_tune.tracking.store import TAG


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
        raise InputError(f"no run {run_id!r} in {uri}") from None
    tags = run.data.tags
    if tags.get(f"{TAG}role") != "trial" or f"{TAG}config" not in tags:
        raise InputError(f"run {run_id} is not a tactile-tune trial with a recorded config")
    parent = client.get_run(tags["mlflow.parentRunId"]).data.tags
    source = parent.get(f"{TAG}data", "synthetic")
    if source != "synthetic" and data is None:
        raise InputError(f"run {run_id} was trained on {source}: pass --data /path/to/{source}")
    if data is not None and not data.is_file():
        raise InputError(f"data file {data} does not exist")
    spec = json.loads(tags[f"{TAG}config"])
    space_name = parent.get(f"{TAG}space", "glove_grid")
    if space_name == "glove_grid":
        _check_protocol(run_id, spec)
    options = json.loads(parent.get(f"{TAG}options", "{}"))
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
