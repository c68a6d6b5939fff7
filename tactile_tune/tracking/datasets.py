"""A sweep's data as MLflow datasets: one per partition it trains, selects or scores on.

Each is a plain record (picklable: it travels in the artifact hook, which Ray Tune keeps
in its state) that becomes an :class:`mlflow.entities.DatasetInput` on every child run,
with MLflow's context tag (``training``, ``validation``, ``test``).  The digest is the
data's own fingerprint (the file's content hash, or the synthetic generator's seeded
output), so two sweeps on the same data name the same datasets; the source says where
the data came from: the real file's path, or ``synthetic`` with the generator's version
and seed.  A metric names the dataset it was computed on by its key's prefix.
"""

from __future__ import annotations

import json

from mlflow.entities import Dataset, DatasetInput, InputTag

CONTEXT_TAG = "mlflow.data.context"  # what mlflow.log_input(context=...) sets
# context -> the prefix of the metrics computed on it
PREFIXES = {"training": "train_", "validation": "val_", "test": "test_"}


def describe(
    name: str,
    context: str,
    digest: str,
    source: dict,
    rows: int,
    profile: dict | None = None,
    prefix: str | None = None,
) -> dict:
    """One dataset: ``name`` (unique per partition), its ``context``, the data's ``digest``,
    its ``source`` (a JSON-able dict: ``{"path": ...}`` or ``{"synthetic": ...}``) and its
    size in ``rows`` (samples), with anything else worth showing in ``profile``."""
    return {
        "name": name,
        "context": context,
        "digest": digest,
        "source": source,
        "profile": {"rows": int(rows), **(profile or {})},
        "prefix": PREFIXES.get(context, "") if prefix is None else prefix,
    }


def inputs(datasets) -> list[DatasetInput]:
    """The run's ``log_inputs`` entries (what the UI's Dataset column and ``run.inputs`` show)."""
    return [
        DatasetInput(
            Dataset(
                name=d["name"],
                digest=d["digest"],
                source_type="local" if "path" in d["source"] else "code",
                source=json.dumps(d["source"], sort_keys=True),
                profile=json.dumps(d["profile"], sort_keys=True),
            ),
            [InputTag(CONTEXT_TAG, d["context"])],
        )
        for d in datasets
    ]


def dataset_of(datasets, metric: str) -> dict | None:
    """The dataset a metric was computed on, by its prefix; None for the others (``lr``)."""
    for d in datasets:
        if d["prefix"] and metric.startswith(d["prefix"]):
            return d
    return None
