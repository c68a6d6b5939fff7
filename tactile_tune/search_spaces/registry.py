"""The search-space registry: one ``Space`` per space, everything the tool needs of it.

A search space is what ``tactile-tune run NAME`` names.  The CLI, the sweep, the reports,
``compare``, space files and ``rerun`` all ask this registry, so a new space is a plan builder,
a module that builds a ``Space``, and one line in ``BUILTIN`` (``docs/design.md``, "Adding a
space, a network, a method"); ``tests/search_spaces/test_registry.py`` then runs it through
the contract.  It imports only ``errors`` and ``search_spaces.base``: every layer may ask it.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tactile_tune.errors import InputError
from tactile_tune.search_spaces.base import SweepPlan

if TYPE_CHECKING:
    from tactile_tune.reports.document import Report
    from tactile_tune.reports.record import SweepRecord


@dataclass
class Prepared:
    """A plan made runnable: data loaded, trainable bound to it."""

    trainable: Any  # the function trainable: (config, done, **params) -> None
    params: dict  # its data, shipped once through the object store
    data_tag: str  # "synthetic" or the data file's name
    artifact_hook: Callable | None  # logs a finished trial's files (see MlflowSweepLogger)
    metric: str  # the metric the live view calls "best"
    summary_columns: tuple[str, ...] = ()  # headers of the report's console summary rows
    summary_caption: str = ""  # a line under the console summary


def _as_recorded(options: dict, spec: dict) -> dict:
    return options


def _one_unit(config: dict) -> float:
    return 1.0


@dataclass(frozen=True)
class Space:
    """One search space: its plans, its data and trainable, its report, and its record's checks."""

    name: str  # the command line's SPACE, the MLflow experiment, every plan's ``space``
    summary: str  # its line in ``tactile-tune list``
    # The grid: (study, profile, sets, threads, **the CLI's space options) -> the plan; an option
    # that is not the space's (``--methods`` for glove_grid) is refused here, naming it.
    plan: Callable[..., SweepPlan]
    studies: Callable[[], list[str]]
    profiles: Callable[[], dict]  # name -> profile (with .name and .description)
    # (plan, data file or None, cache folder) -> the data loaded and the trainable bound to it
    prepare: Callable[[SweepPlan, Path | None, Path], Prepared]
    # (record, folder) -> the papers' tables and figures, and the console summary rows
    report: Callable[[SweepRecord, Path], tuple[Report, list[tuple]]]
    # record -> (the key's column names, configuration key -> metric -> summary), for ``compare``
    compare_cells: Callable[[SweepRecord], tuple[tuple[str, ...], dict[tuple, dict[str, dict]]]]
    # A space file's ``trainable:`` names the space; (parsed file, its path, threads, --set) -> its plan.
    trainable: str
    space_file: Callable[[dict, Path, int, dict[str, str]], SweepPlan]
    precisions: tuple[str, ...]  # what --precision / --set precision may be
    # rerun checks a recorded config as --set checks values: the keys its trainable reads without
    # a default, the settable keys' (type, low, high, low is open), and the --set checks themselves.
    required: tuple[str, ...]
    settable: dict[str, tuple]
    check_settings: Callable[[dict[str, str]], object]
    # --search optuna: (profile, sets, threads, trials, sampler, scheduler, **the CLI's space
    # options) -> the plan; None where the space has no search.
    search_plan: Callable[..., SweepPlan] | None = None
    study_with_search: str = ""  # the refusal of --study with --search optuna
    # A search's confirmation phase: (the best trial's config, repeats) -> its trials.
    best_trials: Callable[[dict, int], list] | None = None
    # The plan's demands on the data, checked before any is generated or read and before Ray
    # starts: (plan, data file or None) -> None, raising InputError.
    check_data: Callable[[SweepPlan, Path | None], None] | None = None
    # rerun: (run id, recorded config) -> None, refusing a trial this version cannot reproduce
    # (another protocol) before its keys are checked.
    check_record: Callable[[str, dict], None] | None = None
    # rerun: (the sweep's recorded data options, the trial's config) -> the options one trial needs.
    rerun_options: Callable[[dict, dict], dict] = _as_recorded
    # A trial config -> its expected cost in relative units: what the ETA, --budget and the
    # racing's first-pass order weigh trials by (glove: epochs x N frames x the network's
    # measured cost).  A common factor changes nothing: only ratios between trials are read.
    cost: Callable[[dict], float] = _one_unit
    # The sweep's end, before its report is built: record -> None, what the space records on
    # the parent run once (glove: inference time per sample).  A report only reads the record.
    finish: Callable[[SweepRecord], None] | None = None


# The built-in spaces: each module defines ``SPACE``.  A new space is one module and one line here.
BUILTIN = (
    "tactile_tune.orchestrator.glove_space",
    "tactile_tune.orchestrator.nshot_space",
)

_SPACES: dict[str, Space] = {}
_loaded = False


def register_space(space: Space) -> Space:
    """Register ``space`` under ``space.name``; another space of that name is refused."""
    _load_builtin()
    return _add(space)


def get_space(name: str) -> Space:
    spaces = all_spaces()
    if name not in spaces:
        raise InputError(f"unknown search space {name!r}; known: {', '.join(spaces)}")
    return spaces[name]


def all_spaces() -> dict[str, Space]:
    """Every registered space by name, the built-in ones first."""
    _load_builtin()
    return dict(_SPACES)


def _add(space: Space) -> Space:
    if space.name in _SPACES and _SPACES[space.name] is not space:
        raise ValueError(f"search space {space.name!r} is registered twice")
    _SPACES[space.name] = space
    return space


def _load_builtin() -> None:
    """Register the built-in spaces on first use.  Their modules import this one (``Space``,
    ``Prepared``) and bind every layer, from the data to the reports, so they are imported
    here only when a space is first asked for."""
    global _loaded
    if _loaded:
        return
    for module in BUILTIN:
        _add(importlib.import_module(module).SPACE)
    _loaded = True
