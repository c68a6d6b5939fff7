"""The nshot search space bound to its data, trainable and tables."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tactile_tune.data.materials import MATERIAL_NAMES, declared_samples, load_materials, synthetic_materials
from tactile_tune.errors import InputError
from tactile_tune.orchestrator.spaces import Prepared, Space
from tactile_tune.search_spaces import nshot, nshot_search
from tactile_tune.search_spaces.base import SweepPlan
from tactile_tune.tracking.nshot_artifacts import NShotArtifacts
from tactile_tune.trainables.nshot import train_nshot
from tactile_tune.trainables.nshot_search import inner_knowledge, is_search_trial, train_nshot_search


def check_data(plan: SweepPlan, data: Path | None) -> None:
    """--shots against the data before any is generated or read (and before Ray starts): the
    synthetic set's samples per class are the generator's, a file's samples its headers'."""
    if data is None:
        nshot.check_against_data(plan, len(MATERIAL_NAMES), plan.options["samples_per_class"])
    elif data.is_file() and data.suffix.lower() in (".npz", ".mat"):
        samples = declared_samples(data)
        most = samples // (nshot.TASK_CLASSES + 1)  # the smallest class's most, of at least C + 1
        if plan.options["max_shot"] > most - 1:
            raise InputError(f"--shots {plan.options['max_shot']} is too large: {data.name} holds {samples} "
                             f"samples of at least {nshot.TASK_CLASSES + 1} classes, so n can be at most "
                             f"{most - 1}")


def prepare(plan: SweepPlan, data: Path | None, cache_dir: Path) -> Prepared:
    if data is None:
        ds = synthetic_materials(cache_dir / "data", seed=0,
                                 samples_per_class=plan.options["samples_per_class"])
    else:
        if data.suffix.lower() not in (".npz", ".mat"):
            raise InputError(f"material data must be a .npz or .mat file, got {data}")
        ds = load_materials(data)
    nshot.check_against_data(plan, len(ds.classes), int(np.bincount(ds.y).min()))
    spec = plan.search.base if plan.search is not None else plan.trials[0].config
    if is_search_trial(spec):  # a search, or the rerun of one of its trials
        if len(ds.classes) < nshot_search.min_classes():
            raise InputError(f"the data has {len(ds.classes)} classes; an nshot search needs at least "
                             f"{nshot_search.min_classes()} ({nshot.TASK_CLASSES} task, "
                             f"{nshot_search.INNER_VAL_CLASSES} inner-validation, 2 inner-knowledge)")
        return Prepared(
            trainable=train_nshot_search,
            params={"data": ds, "inner": inner_knowledge(ds, spec, cache_dir)},
            data_tag=ds.source,
            artifact_hook=NShotArtifacts(ds.X.shape[1]),
            metric=nshot_search.METRIC,
            summary_columns=("method", "shots", "accuracy %", "±95% CI"),
        )
    return Prepared(
        trainable=train_nshot,
        params={"data": ds},
        data_tag=ds.source,
        artifact_hook=NShotArtifacts(ds.X.shape[1]),
        metric=_metric(plan),
        summary_columns=("method", "shots", "accuracy %", "±95% CI"),
    )


def _metric(plan: SweepPlan) -> str:
    cfg = plan.trials[0].config
    return f"acc_{cfg['methods'][-1] if 'OL-mean' not in cfg['methods'] else 'OL-mean'}_{cfg['shots'][0]}shot"


def _plan(study="all", profile="quick", sets=None, threads=1, methods=None, shots=None,
          splits=None, runs=None, **extra) -> SweepPlan:
    return nshot.plan(profile, methods, shots, splits, runs, sets, threads, study)


SPACE = Space(
    name="nshot",
    summary="the material paper's n-shot transfer protocol (NK, NN, Siamese, OL-FCL, OL, OL-opt, OL-mean)",
    plan=_plan,
    prepare=prepare,
    check_data=check_data,
    studies=nshot.study_names,
    profiles=lambda: nshot.PROFILES,
    best_trials=nshot_search.best_trials,
)
