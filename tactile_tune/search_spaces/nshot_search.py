"""An Optuna search over one n-shot method's own knobs, on knowledge-set episodes.

``tactile-tune run nshot --search optuna --set method=OL-mean`` tunes the
method's hyperparameters (its ``hparam_names``) without touching a task
class: the knowledge classes of split 0 are divided, from a fixed seed, into
6 inner-validation classes and the rest (inner-knowledge).  TactNet-II is
trained once on the inner-knowledge classes, and every trial fits the method
with its suggested knobs on R episodes of the inner-validation classes
(n shots each, the rest of each class as queries).  The objective ``val_acc``
is the mean accuracy over the episodes and the n values.

After the search, the best knobs go through the real protocol (the held-out
task classes of the profile's splits) beside the method's default knobs: the
confirmation trials are ordinary per-split trials with both, the defaults
under the method's name and the best knobs under ``<method>-tuned``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from tactile_tune.errors import InputError
from tactile_tune.methods.registry import method_hparams, method_names
from tactile_tune.search_spaces.base import SweepPlan, TrialSpec, check_profile, parse_setting, typed
from tactile_tune.search_spaces.nshot import DEFAULTS, PROFILES, SETTABLE, NShotProfile, check_counts, parse_shots
from tactile_tune.search_spaces.search import Dist, Search
from tactile_tune.trials import INNER_METRIC, INNER_SPLIT, INNER_VAL_CLASSES, TASK_CLASSES, TrialConfig, short_value

TUNED = "-tuned"  # the confirmation's label of the best knobs: "OL-mean-tuned"


@dataclass(frozen=True)
class Knob:
    """A method hyperparameter the search may vary: its type and range, and its default distribution."""

    kind: type
    low: float | None
    high: float | None
    low_open: bool
    dist: Callable[[dict], Dist]  # from the plan's settings (the profile's budgets)


# The knobs of the registered methods, by hparam name.  Rates and strengths are log-uniform;
# budgets are integer ranges around the profile's.  OL-mean's and OL-opt's ``s`` spans six
# decades around the computed 1/(2 sigma^2), about 1e2 after the smoke profile's knowledge
# training on the synthetic set (Fig. 5 sweeps 0.01x to 100x of it).
KNOBS = {
    "steps": Knob(
        int, 1, 100_000, False, lambda c: Dist("randint", (max(1, c["finetune_steps"] // 4), 4 * c["finetune_steps"]))
    ),
    "s": Knob(float, 0.0, None, True, lambda c: Dist("loguniform", (1e-2, 1e4))),
    "lr": Knob(float, 0.0, 1.0, True, lambda c: Dist("loguniform", (1e-4, 1e-1))),
    "epochs": Knob(int, 1, 10_000, False, lambda c: Dist("randint", (max(1, c["nk_epochs"] // 2), 2 * c["nk_epochs"]))),
    "batch_size": Knob(int, 1, 65_536, False, lambda c: Dist("choice", (8, 16, 32, 64))),
}
# Knowledge-side settings a search may fix with --set (the method's own knobs come on top).
FIXABLE = ("knowledge_epochs", "knowledge_lr", "l2", "finetune_steps", "nk_epochs", "feature_dim")


def knobs_of(method: str) -> list[str]:
    """The method's searchable knobs, in its ``hparam_names`` order (NK's search_episodes has none;
    what a method lists as ``unsearched``, e.g. OL-FCL's step cap, is left out)."""
    hparams, unsearched = method_hparams(method)
    return [k for k in hparams if k in KNOBS and k not in unsearched]


def searchable_methods() -> list[str]:
    return [m for m in method_names() if knobs_of(m)]


def min_classes() -> int:
    """Task classes, inner-validation classes, and at least two inner-knowledge classes."""
    return TASK_CLASSES + INNER_VAL_CLASSES + 2


def _method(sets: dict) -> str:
    names = searchable_methods()
    if "method" not in sets:
        raise InputError(
            f"nshot --search optuna needs --set method=NAME, one of the methods with knobs: {', '.join(names)}"
        )
    raw = sets["method"]
    by_lower = {n.lower(): n for n in method_names()}
    if raw.lower() not in by_lower:
        raise InputError(f"unknown method {raw!r}; methods with knobs to search: {', '.join(names)}")
    name = by_lower[raw.lower()]
    if name not in names:
        raise InputError(f"method {name} has no knobs to search; methods with knobs: {', '.join(names)}")
    return name


def search_plan(
    profile: str,
    sets: dict[str, str],
    threads: int,
    trials: int,
    sampler: str,
    scheduler: str,
    shots: str | None = None,
    splits: int | None = None,
    runs: int | None = None,
) -> SweepPlan:
    """Optuna over ``--set method=``'s knobs; a knob given with ``--set`` is fixed, not searched."""
    check_profile(profile, PROFILES)
    if scheduler == "asha":
        raise InputError(
            "--scheduler asha does not apply to nshot: a searched trial scores its episodes "
            "once, with no epochs to stop early"
        )
    prof = PROFILES[profile]
    method = _method(sets)
    knobs = knobs_of(method)
    fixed, over = _parse_sets(sets, method, knobs)
    check_counts(splits, runs)
    n_values = parse_shots(shots, prof.shots)
    base = _knowledge_settings(prof, over)
    dists = {k: KNOBS[k].dist(base) for k in knobs if k not in fixed}
    n_runs, n_splits = runs or prof.runs, splits or prof.splits
    study = f"search-{method}"
    base.update(
        {
            "study": study,
            "space": "nshot",
            "method": method,
            "searched": sorted(dists),
            "knobs": knobs,
            **fixed,
            "split": INNER_SPLIT,
            "shots": list(n_values),
            "runs": n_runs,
            "threads": threads,
            "last_step": 1,
        }
    )
    search = Search(dists, trials, base, sampler=sampler, scheduler=scheduler, repeats=n_splits, metric=INNER_METRIC)
    return SweepPlan(
        "nshot",
        study,
        profile,
        [],
        search=search,
        options={"max_shot": max(n_values), "samples_per_class": prof.samples_per_class},
        description=_describe(method, search, prof, n_values, n_runs),
    )


def _parse_sets(sets: dict[str, str], method: str, knobs: list[str]) -> tuple[dict, dict]:
    """(the method's knobs that ``--set`` fixes, the knowledge-side settings it fixes)."""
    fixed, over = {}, {}
    for key, raw in sets.items():
        if key == "method":
            continue
        if key in knobs:
            k = KNOBS[key]
            fixed[key] = typed(key, raw, k.kind, k.low, k.high, k.low_open)
        elif key in FIXABLE:
            over[key] = parse_setting(key, raw, SETTABLE[key])
        else:
            raise InputError(
                f"unknown --set key {key!r} for nshot --search optuna; known: method, "
                f"{', '.join(FIXABLE)}, and {method}'s knobs {', '.join(knobs)}"
            )
    return fixed, over


def _knowledge_settings(prof: NShotProfile, over: dict) -> dict:
    """The knowledge network's settings every trial shares: the profile's budgets, then ``--set``."""
    base = {k: v for k, v in DEFAULTS.items() if k != "margin"}
    base.update(
        {
            "knowledge_epochs": prof.knowledge_epochs,
            "finetune_steps": prof.finetune_steps,
            "nk_epochs": prof.nk_epochs,
            # The confirmation's protocol (best_trials): NK's step floor, and OL's default L2
            # searched on each split's knowledge classes unless --set l2= fixes it.  The search
            # trials' own inner knowledge net keeps ``l2``.
            "nk_steps": prof.nk_steps,
            "l2_grid": [] if "l2" in over else list(prof.l2_grid),
            "l2_epochs": prof.l2_epochs,
            **over,
        }
    )
    return base


def _describe(method: str, search: Search, prof: NShotProfile, n_values: tuple[int, ...], n_runs: int) -> str:
    what = ", ".join(f"{k} {d.describe()}" for k, d in sorted(search.params.items()))
    return (
        f"Material paper n-shot: {method}'s knobs searched by Optuna ({search.sampler}) on knowledge-set "
        f"episodes, {search.trials} trials over {what}; each trial scores {n_runs} episodes of "
        f"{INNER_VAL_CLASSES} inner-validation classes (split {INNER_SPLIT}'s knowledge classes, "
        f"no task class), n in {{{','.join(map(str, n_values))}}}. Then the best and the default "
        f"knobs on {search.repeats} class splits' task classes, {prof.name} profile."
    )


def best_trials(best: dict, repeats: int) -> list[TrialSpec]:
    """The real protocol on ``repeats`` class splits: the method's defaults and its best knobs."""
    method = best["method"]
    # The knowledge side's settings, without the method and its knobs (they go under "tuned"); no
    # Siamese settings: a method with knobs needs no Siamese twin (train_nshot reads them only then).
    own = {"method", *best["knobs"]}
    cfg = {k: v for k, v in TrialConfig(best).settings().items() if k not in own}
    if cfg.get("l2_grid"):  # the real protocol searches OL's default L2 per split, as a grid sweep does
        cfg.pop("l2", None)
    cfg.update(
        {"study": "best", "methods": [method], "tuned": {method: {k: best[k] for k in best["knobs"]}}, "s_factors": []}
    )
    label = " ".join(f"{k}={short_value(best[k])}" for k in best["knobs"])
    return [
        TrialSpec(
            key=f"nshot/best/split={i}",
            study="best",
            repeat=i,
            run_name=f"split {i} {method} {label}",
            config={**cfg, "split": i, "repeat": i, "seed": i, "value": label},
        )
        for i in range(repeats)
    ]
