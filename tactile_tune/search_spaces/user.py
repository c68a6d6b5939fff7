"""User-defined search spaces: a YAML (or TOML) file over a registered trainable.

    trainable: glove            # the glove trainable (nshot: see docs/search.md)
    name: small-lr              # the study name (default: the file's stem)
    profile: smoke              # smoke, quick or paper: data size, epochs, eval subset
    repeats: 2                  # seeds per grid point, or confirmation repeats of a search
    fixed: {arch: resnet18, epochs: 3}
    grid: {lr: [0.001, 0.01], batch_size: [32, 64]}       # every combination ...
    search: {lr: {loguniform: [1.0e-5, 1.0e-2]}}           # ... or an Optuna search
    trials: 20
    sampler: tpe
    scheduler: asha

Every value is checked as ``--set`` checks it, and the file's text is logged on
the sweep's parent run as ``space.yaml``, so a sweep can be rerun from its record.
``trainable`` names a registered space (its ``Space.trainable``), which builds the plan.
"""

from __future__ import annotations

import itertools
import math
import re
import tomllib
from pathlib import Path

import yaml

from tactile_tune.errors import InputError
from tactile_tune.search_spaces import glove_grid
from tactile_tune.search_spaces.base import SweepPlan, TrialSpec, check_profile, fmt, shown
from tactile_tune.search_spaces.glove_profiles import PROFILES
from tactile_tune.search_spaces.search import MAX_TRIALS, Dist

# A space file is a few lines; this is far more, and parses in well under a second.
MAX_FILE_BYTES = 64 << 10
KEYS = ("trainable", "name", "profile", "repeats", "fixed", "grid", "search", "trials", "sampler", "scheduler")
SUFFIXES = (".yaml", ".yml", ".toml")
# libyaml's safe loader where PyYAML has it (its wheels do): fast, and it refuses nesting deeper
# than 1000, where the pure-Python one takes seconds to end in a RecursionError.
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def is_space_file(arg: str) -> bool:
    return arg.lower().endswith(SUFFIXES)


def load(path: Path, threads: int = 1, sets: dict[str, str] | None = None) -> SweepPlan:
    """The plan of a space file, built by the registered space whose trainable it names."""
    from tactile_tune.search_spaces.registry import all_spaces

    text = _read(path)
    spec = _parse(path, text)
    where = path.name
    unknown = [k for k in spec if k not in KEYS]
    if unknown:
        raise InputError(f"unknown key {shown(unknown[0])} in {where}; known: {', '.join(KEYS)}")
    trainable = _get(spec, "trainable", str, where, required=True)
    spaces = {sp.trainable: sp for sp in all_spaces().values()}
    if trainable not in spaces:
        raise InputError(f"unknown trainable {shown(trainable)} in {where}; known: {', '.join(spaces)}")
    plan = spaces[trainable].space_file(spec, path, threads, sets or {})
    plan.options["space_file"] = text
    return plan


def glove_plan(spec: dict, path: Path, threads: int, sets: dict[str, str]) -> SweepPlan:
    """A space file over the glove trainable: a grid or an Optuna search of its parameters."""
    where = path.name
    name = _get(spec, "name", str, where) or re.sub(r"[^A-Za-z0-9_-]", "-", path.stem)
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_-]{0,40}", name) or name in ("search", "best"):
        raise InputError(f"bad name {shown(name)} in {where}: letters, digits, '_' or '-', not 'search' or 'best'")
    profile = _get(spec, "profile", str, where) or "quick"
    check_profile(profile, PROFILES, where)
    fixed = _settings(_get(spec, "fixed", dict, where) or {}, f"fixed in {where}")
    repeats = _get(spec, "repeats", int, where)
    if repeats is not None:
        _, lo, hi, _ = glove_grid.SETTABLE["repeats"]
        if not lo <= repeats <= hi:
            raise InputError(f"repeats={repeats} in {where} is out of range: must be >= {lo} and <= {hi}")
        fixed["repeats"] = repeats
    fixed.update(glove_grid.parse_overrides(sets))
    grid, search = spec.get("grid"), spec.get("search")
    if (grid is None) == (search is None):
        raise InputError(f"{where} needs exactly one of 'grid' or 'search'")
    if search is None:
        for k in ("trials", "sampler", "scheduler"):
            if k in spec:
                raise InputError(f"{k!r} in {where} goes with 'search', not 'grid'")
        return _grid_plan(name, profile, _get(spec, "grid", dict, where), fixed, threads, where)
    dists = _dists(_get(spec, "search", dict, where), where)
    trials = _get(spec, "trials", int, where, required=True)
    return glove_grid.search_plan(
        profile,
        {},
        threads,
        trials,
        _get(spec, "sampler", str, where) or "tpe",
        _get(spec, "scheduler", str, where) or "fifo",
        dists=dists,
        fixed=fixed,
        name=name,
    )


def _read(path: Path) -> str:
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)  # bounded: the path may be a huge file or a device
        if len(data) > MAX_FILE_BYTES:
            raise InputError(f"space file {path} is over {MAX_FILE_BYTES >> 10} KiB; a space file is a few lines")
        return data.decode()
    except FileNotFoundError:
        raise InputError(f"space file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read space file {path}: {e}") from None


def _parse(path: Path, text: str) -> dict:
    try:
        spec = tomllib.loads(text) if path.suffix.lower() == ".toml" else yaml.load(text, Loader=_YAML_LOADER)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark else ""
        raise InputError(f"bad YAML in {path.name}{at}: {_one_line(getattr(e, 'problem', None) or e)}") from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"bad TOML in {path.name}: {_one_line(e)}") from None
    except RecursionError:
        raise InputError(f"bad {_format(path)} in {path.name}: nested too deeply") from None
    except ValueError as e:  # an integer too long to convert, say
        raise InputError(f"bad {_format(path)} in {path.name}: {_one_line(e)}") from None
    if not isinstance(spec, dict):
        raise InputError(f"{path.name} must be a mapping of keys ({', '.join(KEYS)})")
    return spec


def _one_line(message) -> str:
    """A parser's message on one line (PyYAML's reader errors span three), cut short."""
    return " ".join(str(message).split())[:200]


def _format(path: Path) -> str:
    return "TOML" if path.suffix.lower() == ".toml" else "YAML"


def _get(spec: dict, key: str, kind: type, where: str, required: bool = False):
    if key not in spec or spec[key] is None:
        if required:
            raise InputError(f"{where} is missing {key!r}")
        return None
    value = spec[key]
    if kind is int and isinstance(value, bool) or not isinstance(value, kind):
        raise InputError(f"{key!r} in {where} must be {_a(kind)}, got {type(value).__name__} {shown(value)}")
    return value


def _a(kind: type) -> str:
    return {int: "an integer", str: "a string", dict: "a mapping", list: "a list"}.get(kind, kind.__name__)


def _settings(values: dict, where: str) -> dict:
    """Check values as ``--set`` does (names, types, ranges), keeping YAML's types out of it."""
    if any(isinstance(v, (dict, list, bool)) for v in values.values()):
        bad = next(k for k, v in values.items() if isinstance(v, (dict, list, bool)))
        raise InputError(f"{shown(bad)} in {where} must be a single number or name, got {shown(values[bad])}")
    return glove_grid.parse_overrides({k: str(v) for k, v in values.items()})


def _grid_plan(name: str, profile: str, grid: dict, fixed: dict, threads: int, where: str) -> SweepPlan:
    if not grid:
        raise InputError(f"the grid in {where} is empty")
    axes = {}
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise InputError(f"grid values of {shown(key)} in {where} must be a non-empty list, got {shown(values)}")
        if key in fixed:
            raise InputError(f"{key!r} in {where} is both fixed and in the grid")
        axes[key] = [_settings({key: v}, f"grid in {where}")[key] for v in values]
    prof = PROFILES[profile]
    repeats = fixed.pop("repeats", prof.repeats)
    planned = math.prod(len(v) for v in axes.values()) * repeats  # counted before they are built
    if planned > MAX_TRIALS:
        raise InputError(
            f"the grid in {where} is {planned} trials ({' x '.join(str(len(v)) for v in axes.values())}"
            f" values x {repeats} repeats); at most {MAX_TRIALS}"
        )
    base = {
        **glove_grid.BASE,
        "epochs": prof.epochs(glove_grid.BASE["epochs"]),
        **{k: v for k, v in fixed.items() if k in glove_grid.BASE},
    }
    trials = []
    for combo in itertools.product(*axes.values()):
        point = dict(zip(axes, combo))
        cfg = {**base, **point}
        label = ",".join(f"{k}={fmt(v)}" for k, v in point.items())
        for r in range(repeats):
            trials.append(
                TrialSpec(
                    key=f"glove_grid/{name}/{label}/repeat={r}",
                    study=name,
                    repeat=r,
                    run_name=f"{cfg['arch']} {label.replace(',', ' ')} rep={r}",
                    config={
                        **cfg,
                        "study": name,
                        "value": label,
                        "repeat": r,
                        "seed": r,
                        "samples_per_epoch": fixed.get("samples_per_epoch", prof.samples_per_epoch),
                        **{k: fixed[k] for k in ("fail_at_epoch", *glove_grid.WHEN_SET) if k in fixed},
                        "threads": threads,
                        "read_at": [cfg["epochs"]],
                    },
                )
            )
    return SweepPlan(
        "glove_grid",
        name,
        profile,
        trials,
        description=(
            f"User-defined space {name} ({where}): a grid over "
            f"{', '.join(axes)} on the {prof.name} profile, {len(trials)} trials, "
            f"{repeats} repeat(s) per point."
        ),
        options={**glove_grid.data_options(fixed), "n_values": sorted({t.config["n_frames"] for t in trials})},
    )


def _dists(search: dict, where: str) -> dict[str, Dist]:
    if not search:
        raise InputError(f"the search in {where} is empty")
    out = {}
    for key, d in search.items():
        if key not in glove_grid.SETTABLE:
            raise InputError(
                f"unknown parameter {shown(key)} in the search in {where}; known: {', '.join(glove_grid.SETTABLE)}"
            )
        if not isinstance(d, dict) or len(d) != 1 or not isinstance(next(iter(d.values())), list):
            raise InputError(
                f"search {shown(key)} in {where} must look like {{loguniform: [low, high]}}, "
                f"{{uniform: [low, high]}}, {{randint: [low, high]}} or {{choice: [a, b]}}"
            )
        kind, args = next(iter(d.items()))
        out[key] = Dist(kind, tuple(args))  # its values are checked as --set checks them, in search_plan
    return out
