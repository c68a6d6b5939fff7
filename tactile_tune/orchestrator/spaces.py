"""What the orchestrator needs from a search space, bound to its trainable and tracking."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tactile_tune.errors import InputError
from tactile_tune.search_spaces.base import SweepPlan


@dataclass
class Prepared:
    """A plan made runnable: data loaded, trainable bound to it."""

    trainable: Any                   # the function trainable: (config, done, **params) -> None
    params: dict                     # its data, shipped once through the object store
    data_tag: str                    # "synthetic" or the data file's name
    artifact_hook: Callable | None   # logs a finished trial's files (see MlflowSweepLogger)
    metric: str                      # the metric the live view calls "best"
    summary_columns: tuple[str, ...] = ()  # headers of the report's console summary rows
    summary_caption: str = ""               # a line under the console summary


@dataclass(frozen=True)
class Space:
    name: str
    summary: str
    plan: Callable[..., SweepPlan]
    prepare: Callable[[SweepPlan, Path | None, Path], Prepared]
    studies: Callable[[], list[str]]
    profiles: Callable[[], dict]
    # A search's confirmation phase: (the best trial's config, repeats) -> its trials.
    best_trials: Callable[[dict, int], list] | None = None
    # The plan's demands on the data, checked before any is generated or read and before Ray
    # starts: (plan, data file or None) -> None, raising InputError.
    check_data: Callable[[SweepPlan, Path | None], None] | None = None


def get_space(name: str) -> Space:
    spaces = all_spaces()
    if name not in spaces:
        raise InputError(f"unknown search space {name!r}; known: {', '.join(spaces)}")
    return spaces[name]


def all_spaces() -> dict[str, Space]:
    from tactile_tune.orchestrator import glove_space, nshot_space

    return {s.name: s for s in (glove_space.SPACE, nshot_space.SPACE)}
