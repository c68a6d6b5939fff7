"""``tactile-tune rerun RUN_ID``: one recorded trial again, from its record alone.

The child run holds its whole trial config (tag ``tactile_tune.config``) and
its parent the plan's data options (``tactile_tune.options``), profile and data
source.  The trial runs once more on a local Ray instance, outside any sweep
(nothing is written to MLflow), and its final metrics are compared with the
recorded ones.  On the CPU, with the seed and one thread per trial, training is
deterministic, so the default tolerance is tight; on a GPU, pass a looser one.
"""

from __future__ import annotations

import json
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

from tactile_tune.errors import InputError
from tactile_tune.methods.registry import parse_methods
from tactile_tune.search_spaces import nshot
from tactile_tune.search_spaces.base import SweepPlan, TrialSpec, check_profile, shown, typed
from tactile_tune.search_spaces.nshot_search import searchable_methods
from tactile_tune.search_spaces.registry import Space, all_spaces, get_space
from tactile_tune.tracking.store import TAG, open_store, redact


@dataclass
class Rerun:
    run_name: str
    rows: list[tuple[str, float, float]]  # metric, recorded, rerun
    tolerance: float

    @property
    def reproduced(self) -> bool:
        return bool(self.rows) and all(abs(a - b) <= self.tolerance for _, a, b in self.rows)


def rerun(run_id: str, tracking_uri: str | None, data: Path | None, tolerance: float, cache_dir: Path) -> Rerun:
    from mlflow.exceptions import MlflowException

    uri, client = open_store(tracking_uri)
    try:
        run = client.get_run(run_id)
    except MlflowException:
        raise InputError(f"no run {run_id!r} in {redact(uri)}") from None
    tags = run.data.tags
    if tags.get(f"{TAG}role") != "trial" or f"{TAG}config" not in tags:
        raise InputError(f"run {run_id} is not a tactile-tune trial with a recorded config")
    parent = client.get_run(tags["mlflow.parentRunId"]).data.tags
    source = parent.get(f"{TAG}data", "synthetic")
    if source != "synthetic" and data is None:
        raise InputError(f"run {run_id} was trained on {source}: pass --data /path/to/{source}")
    if data is not None and not data.is_file():
        raise InputError(f"data file {data} does not exist")
    space_name = parent.get(f"{TAG}space", "glove_grid")
    spec = _recorded_config(run_id, tags[f"{TAG}config"], space_name)
    try:
        options = json.loads(parent.get(f"{TAG}options", "{}"))
    except ValueError:
        raise InputError(f"the sweep of run {run_id} has a damaged options tag ({TAG}options)") from None
    space = get_space(space_name)
    profile = parent.get(f"{TAG}profile", "quick")
    options = _check_options(run_id, options, space, profile, spec)
    options = space.rerun_options(options, spec)
    plan = SweepPlan(
        space.name,
        spec["study"],
        profile,
        [TrialSpec(spec["key"], spec["study"], spec["repeat"], spec["run_name"], spec)],
        description=f"rerun of {run_id}",
        options=options,
    )
    prepared = space.prepare(plan, data, cache_dir)
    final = _run_once(prepared, spec)
    recorded = run.data.metrics
    rows = [
        (m, recorded[m], float(final[m]))
        for m in sorted(recorded)
        if m in final
        and m != "epoch_seconds"
        and isinstance(final[m], (int, float))
        and not isinstance(final[m], bool)
        and math.isfinite(float(final[m]))
        and not m.startswith("time")
    ]
    return Rerun(run.info.run_name, rows, tolerance)


# What every recorded trial holds; each space adds the keys its trainable reads without a default.
IDENTITY = {"key": str, "study": str, "run_name": str, "repeat": int, "seed": int}


def _recorded_config(run_id: str, text: str, space_name: str) -> dict:
    """The trial config of the run's tag, checked as ``--set`` values are (type and range):
    a damaged or hand-edited tag is refused here, naming the key, before Ray starts.  A space
    that is not registered is refused after these checks, by name."""
    space = all_spaces().get(space_name)
    try:
        spec = json.loads(text)
    except ValueError:
        raise InputError(f"run {run_id}'s recorded config ({TAG}config) is not valid JSON") from None
    if space is not None and space.check_record is not None and isinstance(spec, dict):
        space.check_record(run_id, spec)  # e.g. an older protocol's trial: that is the reason, not its keys
    try:
        _check_config(spec, space)
    except InputError as e:
        raise InputError(f"run {run_id}'s recorded config ({TAG}config) is damaged: {e}") from None
    return spec


def _check_config(spec, space: Space | None) -> None:
    if not isinstance(spec, dict):
        raise InputError("it is not a JSON object")
    missing = [k for k in (*IDENTITY, *(space.required if space else ())) if k not in spec]
    if missing:
        raise InputError(f"key {missing[0]!r} is missing")
    settable = space.settable if space else {}
    kinds = {**IDENTITY, **{k: kind for k, (kind, *_) in settable.items()}, "protocol": int}
    for key, kind in kinds.items():
        if key in spec and not _is(spec[key], kind):
            raise InputError(f"{key}={spec[key]!r} is not {kind.__name__}")
    if spec["seed"] < 0:
        raise InputError(f"seed={spec['seed']} is out of range: must be >= 0")
    if space is not None:
        # The same checks as --set, but for the trial's identity: a recorded seed is the trial's
        # own (a search's draw, or a confirmation's from trials.BEST_SEED_BASE), not the base
        # seed --set seed gives a grid, whose range it need not keep.
        space.check_settings({k: str(spec[k]) for k in settable if k in spec and k not in IDENTITY})
        for key, check in FLAG_KEYS.get(space.name, {}).items():
            if key in spec:
                check(key, spec[key])


# The trial keys a sweep's own flags set, not --set: each checked as its flag is. nshot's
# --splits makes splits 0..n-1, --runs, --shots and --methods (or a search's --set method=).
def _count(low: int, high: int):
    def check(key, value):
        if not _is(value, int):
            raise InputError(f"{key}={value!r} is not int")
        typed(key, str(value), int, low, high)

    return check


def _shots(key, value):
    if not (isinstance(value, list) and value and all(_is(v, int) for v in value)):
        raise InputError(f"{key}={shown(value)} is not a list of integers")
    if len(value) > nshot.MAX_SHOT_VALUES:
        raise InputError(f"{key}={shown(value)} has more than {nshot.MAX_SHOT_VALUES} values")
    if min(value) < 1:
        raise InputError(f"{key}={shown(value)} is out of range: every n must be >= 1")


def _methods(key, value):
    if not (isinstance(value, list) and value and all(isinstance(v, str) for v in value)):
        raise InputError(f"{key}={shown(value)} is not a list of method names")
    parse_methods(",".join(value))


def _search_method(key, value):
    names = searchable_methods()
    if value not in names:
        raise InputError(f"{key}={shown(value)} is not one of the methods with knobs: {', '.join(names)}")


FLAG_KEYS = {
    "nshot": {
        "split": _count(0, nshot.MAX_SPLITS_OR_RUNS - 1),
        "runs": _count(1, nshot.MAX_SPLITS_OR_RUNS),
        "shots": _shots,
        "methods": _methods,
        "method": _search_method,
    }
}


def _check_options(run_id: str, options, space: Space, profile: str, spec: dict) -> dict:
    """The sweep's recorded data options and profile, checked before they shape the data: a JSON
    object, a profile the space has, ``--set`` keys as ``--set`` checks them, and what the profile
    fixes (nshot's samples per class) equal to the profile's."""

    def damaged(tag: str, why: str) -> InputError:
        return InputError(f"the sweep of run {run_id} has a damaged {tag} tag ({TAG}{tag}): {why}")

    profiles = space.profiles()
    try:
        check_profile(profile, profiles)
    except InputError as e:
        raise damaged("profile", str(e)) from None
    if not isinstance(options, dict):
        raise damaged("options", "it is not a JSON object")
    try:
        space.check_settings({k: str(v) for k, v in options.items() if k in space.settable})
    except InputError as e:
        raise damaged("options", str(e)) from None
    fixed = profiles[profile]
    for key, value in options.items():
        if hasattr(fixed, key) and not isinstance(getattr(fixed, key), (dict, list, tuple)):
            if value != getattr(fixed, key) or type(value) is not type(getattr(fixed, key)):
                raise damaged("options", f"{key}={shown(value)}, but its profile {profile} has {getattr(fixed, key)}")
    if "max_shot" in options and "shots" in spec:  # nshot's data check reads it: the trial's own largest n
        options = {**options, "max_shot": max(spec["shots"])}
    return options


def _is(value, kind: type) -> bool:
    """JSON's spelling of ``kind``: no bools for numbers, and an int is a float too."""
    if isinstance(value, bool):
        return False
    return isinstance(value, (int, float)) if kind is float else isinstance(value, kind)


def _run_once(prepared, spec: dict) -> dict:
    from ray import tune

    from tactile_tune.orchestrator.ray_session import connect

    connect(None)
    trainable = tune.with_resources(tune.with_parameters(prepared.trainable, **prepared.params), {"cpu": 1})
    with tempfile.TemporaryDirectory(prefix="tactile-tune-rerun-") as d:
        tuner = tune.Tuner(
            trainable, param_space={"trial": spec}, run_config=tune.RunConfig(name="rerun", storage_path=d, verbose=0)
        )
        result = tuner.fit()[0]
        if result.error is not None:
            raise InputError(f"the rerun failed: {str(result.error).splitlines()[-1][:200]}")
        return dict(result.metrics)
