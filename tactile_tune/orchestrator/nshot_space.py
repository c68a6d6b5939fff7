"""The nshot search space: its plans, data, trainable, report and record checks, as one ``Space``."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tactile_tune import trials
from tactile_tune.configs import NShotTrial
from tactile_tune.data.materials import declared_samples
from tactile_tune.data.materials_synth import MATERIAL_NAMES
from tactile_tune.errors import InputError
from tactile_tune.search_spaces import nshot, nshot_search
from tactile_tune.search_spaces.base import SweepPlan, parse_setting
from tactile_tune.search_spaces.registry import Prepared, Space

if TYPE_CHECKING:
    from tactile_tune.reports.document import Report
    from tactile_tune.reports.record import SweepRecord

# The trainables, the artifact hook and the report are imported where they are used: the
# registry (a space file's parse, `tactile-tune list`) must not pay for Ray, MLflow or matplotlib.


def check_data(plan: SweepPlan, data: Path | None) -> None:
    """--shots against the data before any is generated or read (and before Ray starts): the
    synthetic set's samples per class are the generator's, a file's samples its headers'."""
    if data is None:
        nshot.check_against_data(plan, len(MATERIAL_NAMES), plan.options["samples_per_class"])
    elif data.is_file() and data.suffix.lower() in (".npz", ".mat"):
        samples = declared_samples(data)
        most = samples // (trials.TASK_CLASSES + 1)  # the smallest class's most, of at least C + 1
        if plan.options["max_shot"] > most - 1:
            raise InputError(
                f"{nshot.shots_named(plan)} is too large: {data.name} holds {samples} "
                f"samples of at least {trials.TASK_CLASSES + 1} classes, so n can be at most "
                f"{most - 1}{nshot.study_hint(plan)}"
            )


def prepare(plan: SweepPlan, data: Path | None, cache_dir: Path) -> Prepared:
    from tactile_tune.data.materials import load_materials
    from tactile_tune.data.materials_synth import synthetic_materials
    from tactile_tune.tracking.nshot_artifacts import NShotArtifacts
    from tactile_tune.trainables.nshot import train_nshot
    from tactile_tune.trainables.nshot_search import (
        inner_knowledge,
        is_search_trial,
        train_nshot_search,
    )

    if data is None:
        ds = synthetic_materials(cache_dir / "data", seed=0, samples_per_class=plan.options["samples_per_class"])
    else:
        if data.suffix.lower() not in (".npz", ".mat"):
            raise InputError(f"material data must be a .npz or .mat file, got {data}")
        ds = load_materials(data)
    nshot.check_against_data(plan, len(ds.classes), int(np.bincount(ds.y).min()))
    datasets = _datasets(ds, data)
    spec = plan.search.base if plan.search is not None else plan.trials[0].config
    if is_search_trial(spec):  # a search, or the rerun of one of its trials
        if len(ds.classes) < nshot_search.min_classes():
            raise InputError(
                f"the data has {len(ds.classes)} classes; an nshot search needs at least "
                f"{nshot_search.min_classes()} ({trials.TASK_CLASSES} task, "
                f"{trials.INNER_VAL_CLASSES} inner-validation, 2 inner-knowledge)"
            )
        return Prepared(
            trainable=train_nshot_search,
            params={"data": ds, "inner": inner_knowledge(ds, spec, cache_dir)},
            data_tag=ds.source,
            artifact_hook=NShotArtifacts(ds.X.shape[1], datasets=datasets),
            metric=trials.INNER_METRIC,
            summary_columns=("method", "shots", "accuracy %", "±95% CI"),
        )
    return Prepared(
        trainable=train_nshot,
        params={"data": ds},
        data_tag=ds.source,
        artifact_hook=NShotArtifacts(ds.X.shape[1], datasets=datasets),
        metric=_metric(plan),
        summary_columns=("method", "shots", "accuracy %", "±95% CI"),
    )


def _datasets(ds, data: Path | None) -> tuple[dict, ...]:
    """The material set as MLflow datasets: a split's knowledge classes train TactNet-II
    (``train_loss``), its task classes score the methods (``acc_*``, ``sigmaR_*``).  Which
    classes are which is the run's ``task_classes`` tag: the data set is the same for all."""
    from tactile_tune.data.materials_synth import GENERATOR_VERSION
    from tactile_tune.tracking.datasets import describe

    if data is None:
        source = {"synthetic": {"generator": "materials", "version": GENERATOR_VERSION, "seed": 0}}
    else:
        source = {"path": str(Path(data).resolve())}
    stem = "synthetic" if data is None else Path(data).stem
    profile = {"classes": len(ds.classes)}
    return (
        describe(f"materials-{stem}", "training", ds.fingerprint, source, len(ds.X), profile, prefix="train_"),
        describe(f"materials-{stem}-task", "test", ds.fingerprint, source, len(ds.X), profile, prefix="acc_"),
    )


def _metric(plan: SweepPlan) -> str:
    cfg = plan.trials[0].config
    return f"acc_{cfg['methods'][-1] if 'OL-mean' not in cfg['methods'] else 'OL-mean'}_{cfg['shots'][0]}shot"


def _plan(
    study="all", profile="quick", sets=None, threads=1, methods=None, shots=None, splits=None, runs=None, **extra
) -> SweepPlan:
    return nshot.plan(profile, methods, shots, splits, runs, sets, threads, study)


def _search_plan(
    profile: str,
    sets: dict,
    threads: int,
    trials: int,
    sampler: str,
    scheduler: str,
    methods: str | None = None,
    shots: str | None = None,
    splits: int | None = None,
    runs: int | None = None,
) -> SweepPlan:
    if methods:
        raise InputError(
            "--methods does not apply to nshot --search optuna: pick the one method to tune with --set method=NAME"
        )
    return nshot_search.search_plan(
        profile, sets, threads, trials, sampler, scheduler, shots=shots, splits=splits, runs=runs
    )


def report(rec: SweepRecord, out: Path) -> tuple[Report, list[tuple]]:
    """Table I and Figs. 4-5 (``reports/nshot.py``)."""
    from tactile_tune.reports.nshot import build

    return build(rec, out)


def compare_cells(rec: SweepRecord) -> tuple[tuple[str, ...], dict[tuple, dict[str, dict]]]:
    """An nshot sweep's configurations (method, shots), on Table I's accuracy: its repeats are the
    class splits (a split's runs share one knowledge network), so n is the number of splits."""
    from tactile_tune.reports.nshot import load_rows, table_one

    out = {}
    for r in table_one(load_rows(rec)):
        out[(r["method"], r["shots"])] = {
            "accuracy": {"n": r["splits"], "mean": r["mean"], "std": r["std"], "ci95": r["ci95"]}
        }
    return ("method", "shots"), out


def _space_file(spec: dict, path: Path, threads: int, sets: dict[str, str]) -> SweepPlan:
    raise InputError(
        f"trainable 'nshot' in a space file is not supported yet ({path.name}); "
        f"use tactile-tune run nshot with --methods/--shots/--set, or "
        f"--search optuna --set method=NAME"
    )


def check_settings(given: dict[str, str]) -> None:
    """A recorded trial's settings, checked as ``--set`` checks them: types, ranges, precision."""
    for key, raw in given.items():
        if key == "l2" and raw == "None":  # searched on the knowledge set (l2_grid), not fixed
            continue
        parse_setting(key, raw, nshot.SETTABLE[key])
    if given.get("precision", "fp32") not in nshot.NSHOT_PRECISIONS:
        raise InputError(f"unknown precision {given['precision']!r}; known: {', '.join(nshot.NSHOT_PRECISIONS)}")


SPACE = Space(
    name="nshot",
    summary=(
        "the material paper's n-shot transfer protocol (NK, NN, Siamese, OL-FCL, OL, OL-opt, OL-mean) "
        "and its sample-efficiency study (OL-mean against NK, n up to 80)"
    ),
    plan=_plan,
    studies=nshot.study_names,
    profiles=lambda: nshot.PROFILES,
    prepare=prepare,
    report=report,
    compare_cells=compare_cells,
    trainable="nshot",
    space_file=_space_file,
    precisions=nshot.NSHOT_PRECISIONS,
    required=NShotTrial.required(),
    settable=nshot.SETTABLE,
    check_settings=check_settings,
    search_plan=_search_plan,
    study_with_search="--study does not apply to nshot --search optuna",
    best_trials=nshot_search.best_trials,
    check_data=check_data,
)
