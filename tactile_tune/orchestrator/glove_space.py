"""The glove_grid search space: its plans, data, trainable, report and record checks, as one ``Space``."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from tactile_tune.configs import GloveTrial
from tactile_tune.errors import InputError
from tactile_tune.search_spaces import glove_grid, user
from tactile_tune.search_spaces.base import SweepPlan
from tactile_tune.search_spaces.glove_profiles import PROFILES
from tactile_tune.search_spaces.registry import Prepared, Space

if TYPE_CHECKING:
    from tactile_tune.reports.document import Report
    from tactile_tune.reports.record import SweepRecord

# The data, the trainable, the artifact hook and the report are imported where they are used:
# the registry (a space file's parse, `tactile-tune list`) must not pay for Ray, MLflow or matplotlib.


def prepare(plan: SweepPlan, data: Path | None, cache_dir: Path) -> Prepared:
    from tactile_tune.data.glove_synth import GENERATOR_VERSION, synthetic_dataset
    from tactile_tune.data.stag import load_stag
    from tactile_tune.glove_bundle import prepare_bundle
    from tactile_tune.reports.findings import COLUMNS
    from tactile_tune.reports.glove import split_note
    from tactile_tune.tracking.glove_artifacts import GloveArtifacts, glove_datasets
    from tactile_tune.trainables.glove import train_glove

    prof = PROFILES[plan.profile]
    norm = plan.options.get("normalization", "stag")
    synth = {"generator": "glove_synth", "version": GENERATOR_VERSION, "seed": 0, "size": prof.synth_size}
    if data is None:
        ds = synthetic_dataset(cache_dir / "data", profile=prof.synth_size, seed=0, normalization=norm)
    else:
        if data.suffix.lower() != ".mat":
            raise InputError(f"glove data must be a STAG metadata .mat file, got {data}")
        ds = load_stag(data, normalization=norm)
    bundle = prepare_bundle(
        ds,
        plan.options["split"],
        set(plan.options["n_values"]),
        seed=0,
        eval_per_class=prof.eval_per_class,
        cache_dir=cache_dir,
    )
    return Prepared(
        trainable=train_glove,
        params={"bundle": bundle},
        data_tag=ds.source,
        artifact_hook=GloveArtifacts(
            bundle.classes,
            bundle.cluster_files,
            datasets=glove_datasets(ds, bundle, data, synth),
        ),
        metric="val_top1",
        summary_columns=COLUMNS,
        summary_caption=split_note(plan.options["split"]),
    )


def report(rec: SweepRecord, out: Path) -> tuple[Report, list[tuple]]:
    """The paper's tables and figures (``reports/glove.py``)."""
    from tactile_tune.reports.glove import build

    return build(rec, out)


def finish(rec: SweepRecord) -> None:
    """At the sweep's end, before its report: the inference times the report shows."""
    from tactile_tune.tracking.inference import record_inference

    record_inference(rec)


def compare_cells(rec: SweepRecord) -> tuple[tuple[str, ...], dict[tuple, dict[str, dict]]]:
    """A glove sweep's configurations (study, value, epoch read), on the four test metrics."""
    from tactile_tune.reports.glove import TEST4
    from tactile_tune.reports.glove_tables import collect
    from tactile_tune.reports.stats import summarize

    groups = collect(rec.client, rec.finished)
    return ("study", "value", "epoch"), {k: {m: summarize(g[m]) for m in TEST4} for k, g in groups.items()}


def _plan(study: str = "all", profile: str = "quick", sets: dict | None = None, threads: int = 1, **extra) -> SweepPlan:
    _refuse_options(extra)
    return glove_grid.plan(study, profile, sets or {}, threads)


def _search_plan(
    profile: str, sets: dict, threads: int, trials: int, sampler: str, scheduler: str, **extra
) -> SweepPlan:
    _refuse_options(extra)
    return glove_grid.search_plan(profile, sets, threads, trials, sampler, scheduler)


def _refuse_options(extra: dict) -> None:
    """The CLI's options of other spaces (``--methods``, ``--shots``...): the first one given is refused."""
    given = [k for k, v in extra.items() if v]
    if given:
        raise InputError(f"--{given[0]} does not apply to glove_grid")


# What each glove protocol version changed, for the refusal to name.
PROTOCOL_CHANGES = {
    2: "ResNet18/ResNet50 with the paper's 7x7/2 stem, STAG's K-means step (one global scale, "
    "n_init 50) and random frames without replacement",
}


def check_record(run_id: str, spec: dict) -> None:
    """A trial recorded under another glove protocol would train a different network or score
    other frames: refuse, naming the change, rather than compare the two.  A protocol that is not
    an integer is left to the config's checks, which name it."""
    recorded = spec.get("protocol", GloveTrial.default("protocol"))
    if isinstance(recorded, bool) or not isinstance(recorded, int):
        return
    if recorded != glove_grid.PROTOCOL:
        change = PROTOCOL_CHANGES.get(max(recorded, glove_grid.PROTOCOL), "")
        raise InputError(
            f"run {run_id} was recorded under glove protocol {recorded}; this version runs "
            f"protocol {glove_grid.PROTOCOL} ({change}), so it cannot reproduce that trial"
        )


def rerun_options(options: dict, spec: dict) -> dict:
    """One trial's rerun selects frames at its own N only: the other N's K-means fits are not made."""
    return {**options, "n_values": [spec["n_frames"]]} if "n_values" in options else options


SPACE = Space(
    name="glove_grid",
    summary="the glove paper's hyperparameter grids (ResNet10-v1/18/50, random or K-means frames)",
    plan=_plan,
    studies=glove_grid.study_names,
    profiles=lambda: PROFILES,
    prepare=prepare,
    report=report,
    compare_cells=compare_cells,
    trainable="glove",
    space_file=user.glove_plan,
    precisions=glove_grid.PRECISIONS,
    required=GloveTrial.required(),
    settable=glove_grid.SETTABLE,
    check_settings=glove_grid.parse_overrides,
    search_plan=_search_plan,
    study_with_search="--study does not apply to --search optuna: it searches every study's parameters",
    best_trials=glove_grid.best_trials,
    check_record=check_record,
    rerun_options=rerun_options,
    cost=glove_grid.relative_cost,
    finish=finish,
)
