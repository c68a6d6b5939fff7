"""A small glove sweep's record written straight into a sqlite MLflow store: for unit tests of
what reads a record (reports/record.py, reports/glove.py) without Ray and without training.

The runs carry what the sweep's writer (tracking/mlflow_callback.py) gives a glove sweep and
what the readers use: the parent's tags, each trial's params, tags, per-epoch metrics and
final files. The values are drawn from a seeded generator; the tests recompute every number
they check from the store, never from here.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mlflow.entities import Metric, Param, RunTag
from mlflow.tracking import MlflowClient

from tactile_tune.reports.glove_tables import METRICS

CLASSES = [f"c{i}" for i in range(27)]


@dataclass
class Store:
    path: Path  # the folder: mlflow.db and mlruns/
    uri: str
    client: MlflowClient
    exp_id: str
    parents: dict[str, str]  # sweep name -> parent run id


def glove_store(path: Path, sweeps: dict[str, tuple[str, list[str]]], repeats: int = 2, epochs: int = 2) -> Store:
    """``sweeps``: name -> (study, values); one finished trial per value and repeat, ``epochs``
    epochs each, read at the last. The values of study ``nframes`` are the frames N."""
    path.mkdir(parents=True, exist_ok=True)
    uri = f"sqlite:///{path / 'mlflow.db'}"
    client = MlflowClient(uri)
    exp_id = client.create_experiment("glove_grid", artifact_location=(path / "mlruns").as_uri())
    rng = np.random.default_rng(0)
    parents = {}
    for name, (study, values) in sweeps.items():
        parent = client.create_run(exp_id, run_name=name)
        pid = parent.info.run_id
        tags = {"role": "sweep", "sweep": name, "space": "glove_grid", "study": study, "profile": "smoke"}
        tags |= {"data": "synthetic", "trials": str(len(values) * repeats), "state": "finished"}
        client.log_batch(pid, tags=[RunTag(f"tactile_tune.{k}", v) for k, v in tags.items()])
        for value in values:
            for r in range(repeats):
                _trial(client, exp_id, pid, study, value, r, epochs, rng, path)
        client.set_terminated(pid, "FINISHED")
        parents[name] = pid
    return Store(path, uri, client, exp_id, parents)


def _trial(client, exp_id, parent_id, study, value, repeat, epochs, rng, tmp: Path) -> str:
    key = f"glove_grid/{study}/{study}={value}/repeat={repeat}"
    run = client.create_run(exp_id, run_name=key, tags={"mlflow.parentRunId": parent_id})
    rid = run.info.run_id
    n = value if study == "nframes" else "1"
    params = {"study": study, "value": value, "arch": "resnet10_v1", "n_frames": n, "epochs": str(epochs)}
    params |= {"seed": str(repeat), "repeat": str(repeat), "lr": "0.001"}
    tags = {"role": "trial", "trial_key": key, "repeat": str(repeat), "study": study, "outcome": "completed"}
    metrics = []
    for step in range(1, epochs + 1):
        top1 = float(rng.uniform(0.2, 0.6))
        for m in METRICS:
            bump = 0.2 if "top3" in m else (0.05 if "cluster" in m else 0.0)
            metrics.append(Metric(m, min(1.0, top1 + bump + float(rng.normal(0, 0.02))), 0, step))
        metrics.append(Metric("train_loss", float(rng.uniform(0.5, 2.0)), 0, step))
    # One write per run: a sqlite store commits each call, seconds apiece on a loaded machine.
    client.log_batch(
        rid,
        metrics=metrics,
        params=[Param(k, v) for k, v in params.items()],
        tags=[RunTag(f"tactile_tune.{k}", v) for k, v in tags.items()],
    )
    cm = rng.integers(1, 4, size=(27, 27))
    per_class = {c: float(cm[i, i] / cm[i].sum()) for i, c in enumerate(CLASSES)}
    client.log_dict(rid, per_class, "per_class.json")
    client.log_dict(rid, {"classes": CLASSES, "matrix": cm.tolist()}, "confusion_matrix.json")
    client.set_terminated(rid, "FINISHED")
    return rid


def copy_of(store: Store, path: Path) -> Store:
    """The same record read from a copy of its folder at ``path`` (the runs keep their artifact
    paths, so they still point at the original's mlruns/)."""
    uri = f"sqlite:///{path / 'mlflow.db'}"
    return Store(path, uri, MlflowClient(uri), store.exp_id, dict(store.parents))


def metric_values(store: Store, sweep: str, metric: str) -> dict[str, list[float]]:
    """value -> the final ``metric`` of each repeat, read back from the store."""
    kids = store.client.search_runs([store.exp_id], f"tags.`mlflow.parentRunId` = '{store.parents[sweep]}'")
    out: dict[str, list[float]] = {}
    for k in sorted(kids, key=lambda r: r.data.params["repeat"]):
        out.setdefault(k.data.params["value"], []).append(k.data.metrics[metric])
    return out


def per_class_of(store: Store, run_id: str) -> dict:
    return json.loads(Path(store.client.download_artifacts(run_id, "per_class.json", str(store.path))).read_text())
