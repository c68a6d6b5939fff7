"""What a sweep needs from an existing Ray cluster.

The checks run right after ``ray.init`` but before any MLflow store is opened
or any sweep state is written, so a refusal leaves nothing behind.  Through a
``ray://`` client, ``fit_on_head`` runs the sweep's Tune driver on the head.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from dataclasses import dataclass

from tactile_tune.errors import InputError, SweepFailure

HEAD_RESOURCE = "node:__internal_head__"  # the resource Ray gives the head node only


def alive_nodes() -> list[dict]:
    """The cluster's live nodes, as ``ray.nodes()`` lists them."""
    import ray

    return [n for n in ray.nodes() if n.get("Alive")]


def head_node_id(nodes: list[dict]) -> str:
    return next(n["NodeID"] for n in nodes if HEAD_RESOURCE in n.get("Resources", {}))


def is_local_store(uri: str) -> bool:
    """A store that is one file or folder on the machine that writes it."""
    return uri.startswith(("sqlite:", "file:"))


def check_store(uri: str, nodes: int, client: bool) -> None:
    """Refuse a local MLflow store where it cannot serve the sweep.

    On a multi-node cluster the record is shared work: a sqlite file lives on
    one machine's disk, is unsafe with several writers (and on NFS), and
    ``mlflow ui`` sees it only there; a tracking server is reachable from
    every machine.  Through a ``ray://`` client the sweep's MLflow writer runs
    on the head node, where this machine's file is not.
    """
    if not is_local_store(uri):
        return
    if client:
        raise InputError(
            f"tracking store {uri} is a local file, but through a ray:// address the "
            f"sweep records from the cluster's head node; use a tracking server "
            f"(--tracking-uri http://host:5000)"
        )
    if nodes > 1:
        raise InputError(
            f"tracking store {uri} is a local file, but the Ray cluster has {nodes} "
            f"nodes; use a tracking server every node can reach "
            f"(--tracking-uri http://host:5000)"
        )


def check_storage(storage: str, nodes: int) -> None:
    """Warn about a plain path as Ray Tune's storage on a multi-node cluster.

    Each trial writes its checkpoints to the storage from the node it runs on,
    and a retried or resumed trial reads them back from wherever it lands; Ray
    fails a trial whose node cannot see the storage path.  A plain path is
    fine only where every node mounts the same filesystem there (NFS), which
    cannot be told from here, so it is a warning, not a refusal.
    """
    if nodes > 1 and "://" not in storage:
        print(
            f"warning: --storage {storage} is a plain path: every one of the {nodes} nodes must "
            f"mount it as a shared filesystem (NFS), or use a URI (s3://, gs://)",
            file=sys.stderr,
            flush=True,
        )


def check_resources(nodes: list[dict], cpus: float, gpus: float) -> None:
    """Warn when no live node could hold one trial: Ray keeps such trials pending.

    A warning, not a refusal: an autoscaling cluster adds the node later.
    """
    fits = [n for n in nodes if n["Resources"].get("CPU", 0) >= cpus and n["Resources"].get("GPU", 0) >= gpus]
    if not fits:
        print(
            f"warning: no node of the Ray cluster has {cpus:g} CPU(s)"
            + (f" and {gpus:g} GPU(s)" if gpus else "")
            + " for one trial; the trials stay pending until a node that has them joins",
            file=sys.stderr,
            flush=True,
        )


def check_cluster(uri: str, storage: str, client: bool, cpus: float, gpus: float) -> int:
    """All the checks of a joined cluster; returns its number of live nodes."""
    nodes = alive_nodes()
    check_store(uri, len(nodes), client)
    check_storage(storage, len(nodes))
    check_resources(nodes, cpus, gpus)
    return len(nodes)


@dataclass
class FitReport:
    """What ``_finish`` needs of the callback after a sweep run on the head node."""

    failed: dict[str, str]
    write_errors: list[str]


def fit_on_head(fit, job) -> FitReport:
    """Through a ``ray://`` client: run ``fit`` (``sweep.fit_job``) as one task on the head node.

    A Ray Client process is not a Ray node, and Ray documents that Tune does not
    work as expected from one.  So the Tune driver, with its callbacks (the MLflow
    writer, the progress line), runs inside the cluster like a Ray job: pinned to
    the head, which outlives worker nodes, with no CPU of its own and no retries.
    The prepared data travels with the task; the MLflow settings of this process
    (``MLFLOW_*``) go with it; its output streams back here.
    """
    import ray
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    portable = getattr(job.prepared.artifact_hook, "portable", None)
    if portable is not None:  # the hook's cached files are on this machine, not the head
        job = dataclasses.replace(job, prepared=dataclasses.replace(job.prepared, artifact_hook=portable()))
    env = {k: v for k, v in os.environ.items() if k.startswith("MLFLOW_")}
    task = ray.remote(num_cpus=0, max_retries=0)(_fit_and_report).options(
        scheduling_strategy=NodeAffinitySchedulingStrategy(head_node_id(alive_nodes()), soft=False),
        runtime_env={"env_vars": env},
    )
    ref = task.remote(fit, job)
    try:
        return ray.get(ref)
    except KeyboardInterrupt:
        ray.cancel(ref)
        raise SweepFailure("interrupted; the sweep's driver on the head node was cancelled") from None
    except ray.exceptions.RayTaskError as e:
        if isinstance(e.cause, (InputError, SweepFailure)):
            raise e.cause from None
        raise


def _fit_and_report(fit, job) -> FitReport:
    """The head-node side of ``fit_on_head``: ``fit(job)`` (``sweep.fit_job`` of a ``sweep.FitJob``)."""
    import mlflow

    mlflow.set_tracking_uri(job.uri)  # model logging goes through the fluent API
    logger = fit(job)
    return FitReport(dict(logger.failed), list(logger.write_errors))
