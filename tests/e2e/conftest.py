"""The e2e tier's markers, and the smoke sweeps recorded once per session for the tests that
only read a record (docs/testing.md)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest
from click.testing import CliRunner

E2E = Path(__file__).resolve().parent

# Every test here runs the real CLI on a real Ray, or a real server, and most take over 10 s
# on 2 cores (docs/testing.md, "Durations"), so they are slow too, except these, measured
# under 10 s (refused before Ray starts, or one small process): ``file::test function``, every
# parametrization of it. A fast test added here goes in this list, and stays in the developer's loop.
FAST = {
    "test_search.py::test_bad_space_files_are_one_line_errors",
    "test_nshot_search.py::test_bad_nshot_searches_are_one_line_errors",
    "test_ui.py::test_the_guard_kills_a_group_that_ignores_sigterm_after_its_grace",
}


def pytest_collection_modifyitems(config, items):
    """Mark by place, not by hand: a conftest's hook sees the whole session's items."""
    for item in items:
        path = Path(str(item.path)).resolve()
        if E2E not in path.parents:
            continue
        item.add_marker(pytest.mark.e2e)
        if f"{path.name}::{item.originalname}" not in FAST:
            item.add_marker(pytest.mark.slow)


@dataclass(frozen=True)
class Record:
    """A finished store: its folder (``mlflow.db``, ``mlruns/``, ``ray_results/``, the data
    cache linked as ``.tactile_tune``) and the console output of each ``run`` that wrote it."""

    path: Path
    outputs: dict[str, str]

    @property
    def uri(self) -> str:
        return f"sqlite:///{self.path / 'mlflow.db'}"


def _record(tmp_path_factory, data_cache, name, runs) -> Record:
    from tactile_tune.cli import main

    d = tmp_path_factory.mktemp(name)
    (d / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    outputs = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(d)
        for key, args in runs.items():
            r = CliRunner().invoke(main, list(args), catch_exceptions=False)
            assert r.exit_code == 0, r.output
            outputs[key] = r.output
    return Record(d, outputs)


@pytest.fixture(scope="session")
def glove_record(tmp_path_factory, ray_address, data_cache) -> Record:
    """The session's glove smoke record: two finished sweeps, ``nframes`` and ``optimized``, two
    repeats each (4 trials a sweep), in one sqlite store. Read it; a test that edits or logs to a
    store works on a copy (``shutil.copytree(..., symlinks=True)``)."""
    smoke = ("run", "glove_grid", "--profile", "smoke", "--set", "repeats=2")
    return _record(
        tmp_path_factory,
        data_cache,
        "glove-record",
        {study: (*smoke, "--study", study, "--name", study) for study in ("nframes", "optimized")},
    )


@pytest.fixture(scope="session")
def nshot_record(tmp_path_factory, ray_address, data_cache) -> Record:
    """The session's nshot smoke record: ``run nshot --profile smoke --methods all`` (the default
    study ``all``: the transfer study's 2 splits and the efficiency study's 1)."""
    return _record(
        tmp_path_factory,
        data_cache,
        "nshot-record",
        {"nshot": ("run", "nshot", "--profile", "smoke", "--methods", "all")},
    )
