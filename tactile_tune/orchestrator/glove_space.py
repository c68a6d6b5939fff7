"""The glove_grid search space bound to its data, trainable and tables."""

from __future__ import annotations

from pathlib import Path


from tactile_tune.data.glove_synth import synthetic_dataset
from tactile_tune.data.stag import load_stag
from tactile_tune.errors import InputError
from tactile_tune.orchestrator.spaces import Prepared, Space
from tactile_tune.reports.findings import COLUMNS
from tactile_tune.reports.glove import split_note
from tactile_tune.search_spaces import glove_grid
from tactile_tune.search_spaces.base import SweepPlan
from tactile_tune.search_spaces.glove_profiles import PROFILES
from tactile_tune.tracking.glove_artifacts import GloveArtifacts
from tactile_tune.trainables.glove import train_glove
from tactile_tune.glove_bundle import prepare_bundle


def prepare(plan: SweepPlan, data: Path | None, cache_dir: Path) -> Prepared:
    prof = PROFILES[plan.profile]
    norm = plan.options.get("normalization", "stag")
    if data is None:
        ds = synthetic_dataset(cache_dir / "data", profile=prof.synth_size, seed=0, normalization=norm)
    else:
        if data.suffix.lower() != ".mat":
            raise InputError(f"glove data must be a STAG metadata .mat file, got {data}")
        ds = load_stag(data, normalization=norm)
    bundle = prepare_bundle(ds, plan.options["split"], set(plan.options["n_values"]), seed=0,
                            eval_per_class=prof.eval_per_class, cache_dir=cache_dir)
    return Prepared(
        trainable=train_glove,
        params={"bundle": bundle},
        data_tag=ds.source,
        artifact_hook=GloveArtifacts(bundle.classes, bundle.cluster_files),
        metric="val_top1",
        summary_columns=COLUMNS,
        summary_caption=split_note(plan.options["split"]),
    )


SPACE = Space(
    name="glove_grid",
    summary="the glove paper's hyperparameter grids (ResNet10-v1/18/50, random or K-means frames)",
    plan=lambda study="all", profile="quick", sets=None, threads=1, **extra: _plan(study, profile, sets, threads, extra),
    prepare=prepare,
    studies=glove_grid.study_names,
    profiles=lambda: PROFILES,
    best_trials=glove_grid.best_trials,
)


def _plan(study, profile, sets, threads, extra) -> SweepPlan:
    unknown = [k for k, v in extra.items() if v]
    if unknown:
        raise InputError(f"--{unknown[0]} does not apply to glove_grid")
    return glove_grid.plan(study, profile, sets or {}, threads)
