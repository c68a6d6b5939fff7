"""The material paper's double cross-validation (Bäuml & Tulbure, ICRA 2019; ``docs/data_materials.md``).

A trial is one class split: C = 6 task classes and the rest as knowledge
classes, drawn once from a seed, the same for every method.  Inside it the
knowledge network is trained once and every requested method x shot x run is
evaluated on the same R sample draws.  The split draw itself is
``tactile_tune.trials.draw_split``: the trainable needs it too.
"""

from __future__ import annotations

from dataclasses import dataclass

from tactile_tune.configs import NShotTrial
from tactile_tune.data.materials import MIN_KNOWLEDGE_CLASSES
from tactile_tune.errors import InputError
from tactile_tune.methods.registry import parse_methods
from tactile_tune.search_spaces.base import SweepPlan, TrialSpec, check_profile, parse_settings, typed
from tactile_tune.trials import TASK_CLASSES

# Fig. 5: OL-mean's accuracy at these multiples of the computed strength s.
S_FACTORS = (0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0)

# What a profile runs when --methods is not given, or is ``all``: Table I's seven, then the two
# episodic baselines.  Named here, not read from the method registry, so that registering a
# method leaves every plan, and so every recorded sweep's digest, as it was; a method registered
# later runs when --methods names it.
TABLE_METHODS = ("NK", "NN", "Siamese", "OL-FCL", "OL", "OL-opt", "OL-mean", "ProtoNet", "SimpleShot")


@dataclass(frozen=True)
class NShotProfile:
    name: str
    splits: int
    runs: int
    shots: tuple[int, ...]
    samples_per_class: int  # synthetic set size (the real set has 100)
    knowledge_epochs: int
    finetune_steps: int
    nk_epochs: int
    siamese_epochs: int
    siamese_pairs: int
    description: str
    # TactNet-II's default L2 (weight decay), searched per split on its knowledge classes only:
    # each value trained for l2_epochs on the knowledge samples less a held-out fifth, scored there.
    l2_grid: tuple[float, ...] = (1e-5, 1e-4, 1e-3, 1e-2)
    l2_epochs: int = 2
    # NK's optimiser-step floor at every n (methods/scratch.py, steps_for): budgets in epochs gave
    # n = 1 a step or two per epoch.  Measured on the knowledge classes (studies/nk_budget.py,
    # docs/benchmarks.md): the paper's 800 gains nothing resolved from twice the steps; quick's 160
    # is about 4 points short at n = 5 of 1280 steps, kept as a cost choice (docs/protocol_nshot.md).
    nk_steps: int = 160
    # Knowledge-class episodes that score each of NK's learning rates (methods/scratch.py): one
    # episode's 180 queries put a standard error of about 3.5 points on an accuracy, more than
    # the gaps between the rates it chose from.
    nk_search_episodes: int = 5
    # The sample-efficiency study (Sec. IV-D): OL-mean against NK over an n grid up to 80. Quick's
    # 6 splits: the report's bootstrap interval needs MIN_BOOTSTRAP_SPLITS = 5, and 6 + 4 transfer
    # trials pack 2 cores evenly.
    efficiency_splits: int = 6
    efficiency_runs: int = 2
    efficiency_shots: tuple[int, ...] = (1, 2, 5, 10, 20, 40, 80)
    methods: tuple[str, ...] = TABLE_METHODS  # the transfer study's, unless --methods names others


PROFILES = {
    p.name: p
    for p in [
        NShotProfile(
            "smoke",
            splits=2,
            runs=2,
            shots=(1, 2),
            samples_per_class=12,
            knowledge_epochs=2,
            finetune_steps=20,
            nk_epochs=2,
            siamese_epochs=1,
            siamese_pairs=256,
            description="seconds; for tests",
            l2_grid=(1e-4, 1e-2),
            l2_epochs=1,
            nk_steps=4,
            nk_search_episodes=2,
            efficiency_splits=1,
            efficiency_runs=2,
            efficiency_shots=(1, 3),
        ),
        # Ten knowledge epochs reach the same few-shot accuracy as twenty on the synthetic set
        # (docs/data_materials.md); the Siamese budget is two knowledge epochs' worth of samples.
        # Four splits, a multiple of 2 and 4 trials at once: with three, one core idled for the
        # whole second round on 2 cores, and four cost little more than three (docs/benchmarks.md).
        NShotProfile(
            "quick",
            splits=4,
            runs=5,
            shots=(1, 5, 10),
            samples_per_class=100,
            knowledge_epochs=10,
            finetune_steps=100,
            nk_epochs=10,
            siamese_epochs=2,
            siamese_pairs=1500,
            # Its wall time is measured in docs/data_materials.md, not named here.
            description="the default",
        ),
        NShotProfile(
            "paper",
            splits=100,
            runs=10,
            shots=(1, 5, 10),
            samples_per_class=100,
            knowledge_epochs=30,
            finetune_steps=200,
            nk_epochs=30,
            siamese_epochs=10,
            siamese_pairs=27000,
            description="the paper's S=100 x R=10, n in {1,5,10}",
            l2_grid=(1e-6, 1e-5, 1e-4, 1e-3, 1e-2),
            l2_epochs=10,
            nk_steps=800,
            efficiency_splits=100,
            efficiency_runs=10,
            efficiency_shots=(1, 2, 3, 4, 5, 6, 8, 10, 12, 15, 20, 25, 30, 40, 50, 60, 70, 80),
        ),
    ]
}
# The --set keys and their rules are NShotTrial's (tactile_tune/configs.py, with what each means).
SETTABLE = NShotTrial.settable()  # key -> (type, low, high, low is open)
# TactNet-II's training loops (knowledge, Siamese, NK) in fp32 or under bf16 autocast;
# auto is bf16 where the device has it natively (docs/benchmarks.md, "nshot in bf16").
NSHOT_PRECISIONS = ("auto", "fp32", "bf16")
# l2 here is the optuna search's fixed value (nshot_search); a plan searches it unless --set l2=X.
DEFAULTS = {"knowledge_lr": 1e-3, "l2": 1e-4, "margin": 1.0, "feature_dim": 64, "precision": "auto"}


# The paper's S = 100 splits and R = 10 runs, with room; a trial is planned per split.
MAX_SPLITS_OR_RUNS = 1000
# At most this many n values in one sweep (the real set's 100 samples per class allow n <= 99).
MAX_SHOT_VALUES = 1000


def parse_shots(spec: str | None, default: tuple[int, ...]) -> tuple[int, ...]:
    """``"1,5,10"`` or a range ``"1..80"``."""
    if not spec:
        return default
    shown = spec if len(spec) <= 40 else spec[:37] + "..."  # the error stays one short line
    out: set[int] = set()
    for part in spec.split(","):
        lo, sep, hi = part.strip().partition("..")
        try:
            low, high = int(lo), int(hi if sep else lo)
        except ValueError:
            raise InputError(f"bad --shots {shown!r}: expected e.g. 1,5,10 or 1..80") from None
        if high - low >= MAX_SHOT_VALUES:  # counted before it is built: 1..10**9 would not end
            raise InputError(f"--shots {shown} has more than {MAX_SHOT_VALUES} values")
        out.update(range(low, high + 1))
        if len(out) > MAX_SHOT_VALUES:
            raise InputError(f"--shots {shown} has more than {MAX_SHOT_VALUES} values")
    if not out or min(out) < 1:
        raise InputError(f"--shots {shown} is out of range: every n must be >= 1")
    return tuple(sorted(out))


def check_counts(splits: int | None, runs: int | None) -> None:
    """``--splits`` and ``--runs``, where given, within 1..MAX_SPLITS_OR_RUNS."""
    for key, value in (("splits", splits), ("runs", runs)):
        if value is not None:
            typed(f"--{key}", str(value), int, 1, MAX_SPLITS_OR_RUNS)


STUDIES = ("transfer", "efficiency")
EFFICIENCY_METHODS = ("OL-mean", "NK")  # Sec. IV-D compares these two


def plan(
    profile: str = "quick",
    methods: str | None = None,
    shots: str | None = None,
    splits: int | None = None,
    runs: int | None = None,
    sets: dict | None = None,
    threads: int = 1,
    study: str = "all",
) -> SweepPlan:
    """The transfer study (Table I, Fig. 5), the efficiency study (Sec. IV-D), or both (``all``).

    ``--methods``, ``--shots``, ``--splits`` and ``--runs`` shape the transfer study; the
    efficiency study's are the profile's (its methods are always OL-mean and NK).
    """
    check_profile(profile, PROFILES)
    if study not in (*STUDIES, "all"):
        raise InputError(f"unknown study {study!r} for nshot; known: {', '.join(STUDIES)}, all")
    prof = PROFILES[profile]
    names = parse_methods(",".join(prof.methods) if methods is None or methods.strip().lower() == "all" else methods)
    n_values = parse_shots(shots, prof.shots)
    check_counts(splits, runs)
    over = parse_settings(sets or {}, SETTABLE, "nshot")
    if over.get("precision", "fp32") not in NSHOT_PRECISIONS:
        raise InputError(
            f"unknown precision {over['precision']!r} for nshot; known: "
            f"{', '.join(NSHOT_PRECISIONS)} (fp16 is glove_grid's, on CUDA)"
        )
    cfg = {
        **DEFAULTS,
        "knowledge_epochs": prof.knowledge_epochs,
        "finetune_steps": prof.finetune_steps,
        "nk_epochs": prof.nk_epochs,
        "nk_steps": prof.nk_steps,
        "nk_search_episodes": prof.nk_search_episodes,
        "siamese_epochs": prof.siamese_epochs,
        "siamese_pairs": prof.siamese_pairs,
        # Without l2, searched on the split's knowledge classes over l2_grid; --set l2=X fixes it.
        "l2_grid": list(prof.l2_grid),
        "l2_epochs": prof.l2_epochs,
        **over,
    }
    if "l2" in over:
        cfg["l2_grid"] = []
    else:
        del cfg["l2"]
    chosen = list(STUDIES) if study == "all" else [study]
    trials, parts = [], []
    if "transfer" in chosen:
        n_splits, n_runs = splits or prof.splits, runs or prof.runs
        trials += _study_trials("transfer", "nshot/split={i}", cfg, names, n_values, n_splits, n_runs, threads, True)
        parts.append(
            f"n-shot transfer: {n_splits} class splits x {n_runs} runs, methods {', '.join(names)}, "
            f"n in {_shots_text(n_values)}"
        )
    if "efficiency" in chosen:
        eff = list(EFFICIENCY_METHODS)
        trials += _study_trials(
            "efficiency",
            "nshot/efficiency/split={i}",
            cfg,
            eff,
            prof.efficiency_shots,
            prof.efficiency_splits,
            prof.efficiency_runs,
            threads,
            False,
        )
        parts.append(
            f"sample efficiency: {prof.efficiency_splits} splits x {prof.efficiency_runs} runs, "
            f"{' against '.join(eff)}, n in {_shots_text(prof.efficiency_shots)}"
        )
    most = max(trials, key=lambda t: max(t.config["shots"])).config
    return SweepPlan(
        "nshot",
        study,
        profile,
        trials,
        description=f"Material paper {'; '.join(parts)}; {prof.name} profile ({prof.description}).",
        options={
            "max_shot": max(most["shots"]),
            "samples_per_class": prof.samples_per_class,
            "shots_from": "--shots" if most["study"] == "transfer" else "the efficiency study's n",
        },
    )


def _study_trials(study, key, cfg, names, n_values, n_splits, n_runs, threads, fig5) -> list[TrialSpec]:
    return [
        TrialSpec(
            key=key.format(i=i),
            study=study,
            repeat=i,
            run_name=f"split {i}" if study == "transfer" else f"{study} split {i}",
            config=NShotTrial.of(
                **cfg,
                study=study,
                split=i,
                repeat=i,
                seed=i,
                methods=list(names),
                shots=list(n_values),
                runs=n_runs,
                threads=threads,
                s_factors=list(S_FACTORS) if fig5 and "OL-mean" in names else [],
            ).to_wire(),
        )
        for i in range(n_splits)
    ]


def check_against_data(plan: SweepPlan, n_classes: int, per_class: int) -> None:
    """The data-dependent limits: enough classes for a split's two partitions (task and
    knowledge classes), enough samples for n shots and a query."""
    need = TASK_CLASSES + MIN_KNOWLEDGE_CLASSES
    if n_classes < need:
        raise InputError(
            f"the data has {n_classes} classes; n-shot needs at least {need} "
            f"({TASK_CLASSES} task and {MIN_KNOWLEDGE_CLASSES} knowledge classes per split)"
        )
    if plan.options["max_shot"] > per_class - 1:
        raise InputError(
            f"{shots_named(plan)} is too large: the smallest class has "
            f"{per_class} samples, so n can be at most {per_class - 1}{study_hint(plan)}"
        )


def shots_named(plan: SweepPlan) -> str:
    """The largest n of a plan, named by where it came from: ``--shots 50`` or the efficiency study's."""
    return f"{plan.options.get('shots_from', '--shots')} {plan.options['max_shot']}"


def study_hint(plan: SweepPlan) -> str:
    efficiency = plan.options.get("shots_from", "--shots") != "--shots"
    return "; --study transfer runs without the efficiency study" if efficiency and plan.study == "all" else ""


def _shots_text(n: tuple[int, ...]) -> str:
    if len(n) > 4 and list(n) == list(range(n[0], n[-1] + 1)):
        return f"{n[0]}..{n[-1]}"
    return "{" + ",".join(map(str, n)) + "}"


def study_names() -> list[str]:
    return list(STUDIES)
