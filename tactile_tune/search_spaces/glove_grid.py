"""The glove paper's one-factor-at-a-time grids (``docs/protocol_glove.md``, "The grids").

Each study varies one parameter over the paper's values with the others fixed,
and every value is repeated (repeat index = seed).  The epochs study and the
architecture-by-epochs table are read off learning curves: one trial per repeat
runs the longest schedule and is read at every epoch value (exact, because the
LR schedule depends only on the epoch index).
"""

from __future__ import annotations

from dataclasses import dataclass

from tactile_tune.configs import GloveTrial
from tactile_tune.data.stag import NORMALIZATIONS, SPLITS
from tactile_tune.errors import InputError
from tactile_tune.models.registry import BATCHNORMS, FUSIONS, model_cost, model_names
from tactile_tune.search_spaces.base import SweepPlan, TrialSpec, check_profile, fmt, parse_settings, shown, typed
from tactile_tune.search_spaces.glove_profiles import PROFILES, GloveProfile
from tactile_tune.trials import BEST_SEED_BASE, TrialConfig

# The glove protocol's version, recorded on every trial: 2 since 2026-12-15 (ResNet18/50 with
# the 7x7/2 stem, STAG's K-means step, random frames without replacement).  A rerun of a
# trial recorded under another version is refused (orchestrator/rerun.py).
PROTOCOL = 2
PRECISIONS = ("auto", "fp32", "bf16", "fp16")
BASE = {
    "arch": "resnet10_v1",
    "lr": 1e-3,
    "epochs": 30,
    "batch_size": 32,
    "dropout": 0.4,
    "n_frames": 1,
    "lr_period": 1000.0,
    "precision": "auto",
    "protocol": PROTOCOL,
}


@dataclass(frozen=True)
class Study:
    name: str
    vary: str
    values: tuple
    fixed: dict
    curve: tuple[int, ...] = ()  # paper epochs to read off one long run; empty = read the end
    summary: str = ""


STUDIES = {
    s.name: s
    for s in [
        Study(
            "lr",
            "lr",
            (1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6),
            {"epochs": 1, "batch_size": 32, "n_frames": 3},
            summary="base learning rate",
        ),
        Study(
            "epochs",
            "epochs",
            (1, 30, 50, 100),
            {"lr": 1e-3, "batch_size": 32, "n_frames": 7},
            curve=(1, 30, 50, 100),
            summary="training length, read off learning curves",
        ),
        Study(
            "batch_size",
            "batch_size",
            (16, 32, 64, 128, 256),
            {"epochs": 30, "n_frames": 1, "lr": 1e-3},
            summary="batch size",
        ),
        Study(
            "dropout",
            "dropout",
            (0.1, 0.2, 0.3, 0.4, 0.5),
            {"lr": 1e-3, "batch_size": 64, "epochs": 30, "n_frames": 1},
            summary="dropout p",
        ),
        Study(
            "nframes",
            "n_frames",
            (1, 2, 3, 4, 5, 6, 7, 8),
            {"lr": 1e-3, "batch_size": 64, "epochs": 30, "dropout": 0.4},
            summary="frames per sample N",
        ),
        Study(
            "arch",
            "arch",
            # resnet18_3x3 beside resnet18: the paper's ResNet18 number has two readings
            # (reports/paper.py, GLOVE_TABLE_2_READINGS), and both are run.
            ("resnet50", "resnet18", "resnet18_3x3", "resnet10_v1"),
            {"lr": 1e-3, "batch_size": 64, "dropout": 0.4, "n_frames": 7, "epochs": 200},
            curve=(1, 30, 50, 100, 200),
            summary="architectures by epochs (Tables 2 and 3)",
        ),
        # **choice**: "before" is the STAG reference code's defaults (Sundaram et al. 2019):
        # batch 32, 30 epochs, lr 1e-3 decaying with period 100, dropout 0.2 between the two
        # stages, and N = 5, its network's default frame count (its script's own default, N = 1,
        # cannot be the paper's "before": there cluster and random top-1 would be equal).
        # "after" is the paper's optimised configuration.
        Study("optimized", "config", ("before", "after"), {}, summary="Table 1: before vs after"),
    ]
}
OPTIMIZED = {
    "before": {"lr": 1e-3, "batch_size": 32, "epochs": 30, "dropout": 0.2, "n_frames": 5, "lr_period": 100.0},
    "after": {"lr": 1e-3, "batch_size": 64, "epochs": 200, "dropout": 0.4, "n_frames": 7},
}
# The trial's own settings are GloveTrial's (tactile_tune/configs.py, with what each means);
# the plan adds its repeats and the data's split.  key -> (type, low, high, low is open)
SETTABLE = {
    **GloveTrial.settable(),
    "repeats": (int, 1, 1000, False),
    "split": (str, None, None, False),
}
# Settings a trial's config carries only where a sweep sets them, so that plans without them
# (and their digests, and the records built from them) stay as they were.
WHEN_SET = ("normalization", "fusion", "batchnorm")


def study_names() -> list[str]:
    return [*STUDIES, "all"]


def parse_overrides(sets: dict[str, str]) -> dict:
    out = parse_settings(sets, SETTABLE)
    if "arch" in out and out["arch"] not in model_names("glove"):
        raise InputError(f"unknown model {out['arch']!r}; known: {', '.join(model_names('glove'))}")
    for key, known in (
        ("split", SPLITS),
        ("precision", PRECISIONS),
        ("normalization", NORMALIZATIONS),
        ("fusion", FUSIONS),
        ("batchnorm", BATCHNORMS),
    ):
        if key in out and out[key] not in known:
            raise InputError(f"unknown {key} {out[key]!r}; known: {', '.join(known)}")
    return out


def check_dist(key: str, dist) -> None:
    """A distribution passes the rules ``--set`` applies to one value: each of a choice's values;
    a range's low and high, of the parameter's type.  A name (arch) takes only a choice."""
    kind, lo, hi, lo_open = SETTABLE[key]
    if dist.kind == "choice":
        for v in dist.args:
            if isinstance(v, bool) or not isinstance(v, (int, float, str)):
                raise InputError(f"choice values of {key} must be numbers or names, got {shown(v)}")
            parse_overrides({key: str(v)})
        return
    fits = {str: (), int: ("randint",), float: ("uniform", "loguniform")}[kind]
    if dist.kind not in fits:
        what = {str: "a name", int: "an integer", float: "a number"}[kind]
        raise InputError(f"{key} is {what}: search it with {' or '.join((*fits, 'choice'))}, not {dist.kind}")
    for v in dist.args:
        typed(key, str(v), kind, lo, hi, lo_open)


def data_options(over: dict) -> dict:
    """The sweep-wide data settings: they shape the bundle every trial shares."""
    return {
        "split": over.get("split", "by_recording"),
        "normalization": over.get("normalization", GloveTrial.default("normalization")),
    }


def plan(study: str, profile: str, sets: dict[str, str], threads: int = 1) -> SweepPlan:
    check_profile(profile, PROFILES)
    if study not in study_names():
        raise InputError(f"unknown study {study!r}; known: {', '.join(study_names())}")
    prof = PROFILES[profile]
    over = parse_overrides(sets)
    chosen = list(STUDIES) if study == "all" else [study]
    for name in chosen:
        vary = STUDIES[name].vary
        clash = sorted(set(over) & set(OPTIMIZED["after"])) if name == "optimized" else ([vary] if vary in over else [])
        if clash and (study != "all" or name != "optimized"):
            raise InputError(f"--set {clash[0]} conflicts with study {name!r}, which varies it")
    trials = _shared([t for name in chosen for t in _study_trials(STUDIES[name], prof, over, threads)])
    # Longest first: the last trials to start are then the short ones, and no slot idles through a
    # long tail (on 2 slots the quick grid's last 200-epoch run used to run alone for a minute).
    trials.sort(key=lambda t: -relative_cost(t.config))
    return SweepPlan(
        "glove_grid",
        study,
        profile,
        trials,
        description=_describe(study, prof, len(trials), over.get("repeats", prof.repeats), over.get("seed", 0)),
        options={**data_options(over), "n_values": sorted({t.config["n_frames"] for t in trials})},
    )


def relative_cost(cfg: dict) -> float:
    """A trial's expected cost, in units of one ResNet10-v1 epoch at N = 1 (plus one for its start):
    the network's cost is the one it was registered with (``models.registry.model_cost``)."""
    return (cfg["epochs"] + 1) * cfg["n_frames"] * model_cost(cfg["arch"])


def _shared(trials: list[TrialSpec]) -> list[TrialSpec]:
    """One trial per distinct computation: studies that share a configuration share its runs.

    In the paper's grid ``dropout=0.4``, ``batch_size=64`` and ``nframes=1`` are the same
    training (lr 1e-3, batch 64, 30 epochs, N 1, p 0.4, same seeds), and ``optimized/after`` is
    ``arch/resnet10_v1``.  The first study keeps the trial; the others are listed in its
    ``aliases`` (``study:value``), and the tables read it for each of them.
    """
    kept: dict[str, TrialSpec] = {}
    for t in trials:
        sig = repr(sorted(TrialConfig(t.config).computation().items()))
        if sig not in kept:
            kept[sig] = t
            continue
        first = kept[sig]
        # An alias is read at the end of the run, the only epoch a non-curve study reads.
        if t.read_at != (t.config["epochs"],):
            kept[sig + t.key] = t  # a learning-curve study keeps its own trial
            continue
        aliases = [*first.config.get("aliases", []), f"{t.config['study']}:{t.config['value']}"]
        kept[sig] = TrialSpec(
            first.key, first.study, first.repeat, first.run_name, {**first.config, "aliases": aliases}, first.read_at
        )
    return list(kept.values())


def _study_trials(study: Study, prof: GloveProfile, over: dict, threads: int) -> list[TrialSpec]:
    values = prof.study_values.get(study.name, study.values)
    values = values[: prof.values_per_study] if prof.values_per_study else values
    if study.vary == "n_frames":
        values = tuple(v for v in values if v <= prof.max_frames)
    curve: tuple[int, ...] = ()
    if study.curve:  # one long run per repeat, read at each epoch value
        curve = tuple(sorted({prof.epochs(e) for e in (values if study.vary == "epochs" else study.curve)}))
        if study.vary == "epochs":
            values = (max(curve),)
    repeats = over.get("repeats", prof.repeats)
    fixed = {k: v for k, v in over.items() if k in BASE}
    data = {k: over[k] for k in WHEN_SET if k in over}
    trials = []
    for value in values:
        cfg = {**BASE, **study.fixed, **prof.study_fixed.get(study.name, {})}
        cfg.update(OPTIMIZED[value] if study.name == "optimized" else {study.vary: value})
        cfg.update(fixed)
        if "epochs" not in fixed and study.vary != "epochs":  # epochs values are already scaled
            cfg["epochs"] = prof.epochs(cfg["epochs"])
        if "n_frames" not in fixed:
            cfg["n_frames"] = min(cfg["n_frames"], prof.max_frames)
        read_at = tuple(e for e in curve if e <= cfg["epochs"]) or (cfg["epochs"],)
        for r in range(repeats):
            label = f"{study.vary}={fmt(value)}"
            trials.append(
                TrialSpec(
                    key=f"glove_grid/{study.name}/{label}/repeat={r}",
                    study=study.name,
                    repeat=r,
                    run_name=f"{cfg['arch']} {label} rep={r}" if study.vary != "arch" else f"{value} rep={r}",
                    config=GloveTrial.of(
                        **cfg,
                        **data,
                        study=study.name,
                        value=fmt(value),
                        repeat=r,
                        seed=over.get("seed", 0) + r,
                        samples_per_epoch=over.get("samples_per_epoch", prof.samples_per_epoch),
                        **({"fail_at_epoch": over["fail_at_epoch"]} if "fail_at_epoch" in over else {}),
                        threads=threads,
                        read_at=list(read_at),
                    ).to_wire(),
                    read_at=read_at,
                )
            )
    return trials


def _describe(study: str, prof: GloveProfile, n: int, repeats: int, seed: int = 0) -> str:
    what = "every study" if study == "all" else f"the {study} study ({STUDIES[study].summary})"
    seeds = f", seeds {seed} to {seed + repeats - 1}" if seed else ""
    return (
        f"Glove paper grid: {what} on the {prof.name} profile ({prof.description}), "
        f"{n} trials, {repeats} repeat(s) per value{seeds}."
    )


def search_dists(prof: GloveProfile) -> dict:
    """The grid studies' parameters as distributions (issue: "Beyond grids")."""
    from tactile_tune.search_spaces.search import Dist

    return {
        "lr": Dist("loguniform", (1e-6, 1e-1)),
        "batch_size": Dist("choice", (16, 32, 64, 128, 256)),
        "dropout": Dist("uniform", (0.1, 0.5)),
        "n_frames": Dist("randint", (1, prof.max_frames)),
    }


def search_plan(
    profile: str,
    sets: dict[str, str],
    threads: int,
    trials: int,
    sampler: str,
    scheduler: str,
    dists: dict | None = None,
    fixed: dict | None = None,
    name: str = "search",
) -> SweepPlan:
    """Optuna over the grid's parameters: whatever ``--set`` (or a YAML space) fixes is not searched."""
    from tactile_tune.search_spaces.search import Search

    check_profile(profile, PROFILES)
    prof = PROFILES[profile]
    over = {**(fixed or {}), **parse_overrides(sets)}
    if "seed" in over:
        raise InputError("--set seed is for grid studies: a search draws each trial's seed itself")
    dists = dists if dists is not None else search_dists(prof)
    for k, d in dists.items():
        if k not in SETTABLE or k in (
            "repeats",
            "seed",
            "fail_at_epoch",
            "split",
            "samples_per_epoch",
            "precision",
            "normalization",
            "batchnorm",
        ):
            raise InputError(
                f"cannot search {shown(k)}; searchable: lr, batch_size, dropout, n_frames, epochs, lr_period, "
                "arch, fusion"
            )
        check_dist(k, d)
    dists = {k: d for k, d in dists.items() if k not in over}
    base = {
        **BASE,
        "epochs": prof.epochs(BASE["epochs"]),
        "n_frames": 1,
        **{k: v for k, v in over.items() if k in BASE},
    }
    base.update(
        {
            "study": name,
            "space": "glove_grid",
            "searched": sorted(dists),
            "samples_per_epoch": over.get("samples_per_epoch", prof.samples_per_epoch),
            "threads": threads,
            **({"fail_at_epoch": over["fail_at_epoch"]} if "fail_at_epoch" in over else {}),
        }
    )
    base["read_at"] = [base["epochs"]]
    search = Search(
        dists, trials, base, sampler=sampler, scheduler=scheduler, repeats=over.get("repeats", prof.repeats)
    )
    n_values = sorted({int(v) for v in _n_values(dists.get("n_frames"), base["n_frames"])})
    what = ", ".join(f"{k} {d.describe()}" for k, d in sorted(dists.items()))
    base.update({k: over[k] for k in WHEN_SET if k in over})
    return SweepPlan(
        "glove_grid",
        name,
        profile,
        [],
        options={**data_options(over), "n_values": n_values},
        description=(
            f"Glove paper parameters searched by Optuna ({sampler}, scheduler {scheduler}) "
            f"on the {prof.name} profile: {trials} trials over {what}, then the best "
            f"configuration {search.repeats} time(s) with fresh seeds."
        ),
        search=search,
    )


def _n_values(dist, default: int) -> list[int]:
    if dist is None:
        return [default]
    if dist.kind == "choice":
        return list(dist.args)
    return list(range(int(dist.args[0]), int(dist.args[1]) + 1))


def best_trials(best: dict, repeats: int) -> list[TrialSpec]:
    """The best searched configuration, ``repeats`` times with fresh seeds."""
    label = best["value"]
    return [
        TrialSpec(
            key=f"glove_grid/best/{label}/repeat={r}",
            study="best",
            repeat=r,
            run_name=f"best {label} rep={r}",
            config={**TrialConfig(best).fresh_repeat(r, BEST_SEED_BASE + r), "study": "best"},
        )
        for r in range(repeats)
    ]
