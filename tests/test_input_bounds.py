"""--shots against the data, refused before any data is generated or read and before Ray starts."""

import os
import time

import numpy as np
import pytest
from click.testing import CliRunner

from tactile_tune.cli import main
from tactile_tune.errors import InputError
from tactile_tune.orchestrator import nshot_space
from tactile_tune.orchestrator.spaces import all_spaces
from tactile_tune.search_spaces import nshot
from tests.data import bombs

# The imports of a run (torch, ray, mlflow, the reports) here, not in a timed test.
all_spaces()
import tactile_tune.orchestrator.sweep  # noqa: E402, F401
import tactile_tune.reports  # noqa: E402, F401


def test_shots_beyond_the_synthetic_set_are_refused_before_it_is_generated(tmp_path, monkeypatch):
    # It took 40 s, 1 GB and left a 220 MB cache behind (.tactile_tune/data/materials_*.npz).
    monkeypatch.chdir(tmp_path)
    start = time.perf_counter()
    result = CliRunner().invoke(main, ["run", "nshot", "--quiet", "--shots", "300000"])
    assert time.perf_counter() - start < 3
    assert result.exit_code == 2
    assert result.stderr.strip().splitlines() == [
        "error: --shots 300000 is too large: the smallest class has 100 samples, so n can be at most 99"]
    assert os.listdir(tmp_path) == []  # no cache, no store, no Ray Tune state


def test_shots_beyond_a_files_declared_samples_are_refused_from_its_headers(tmp_path):
    # 70 samples of at least 7 classes: the smallest class has at most 10, so n <= 9.
    path = bombs.npz(tmp_path / "set.npz", {"X": ((70, 1000, 4, 4), "f4", None), "y": ((70,), "i8", None),
                                           "classes": ((7,), "U4", None)})
    nshot_space.check_data(nshot.plan("quick", shots="1,9"), path)
    with pytest.raises(InputError, match=r"^--shots 10 is too large: set.npz holds 70 samples of at least 7 "
                                         r"classes, so n can be at most 9$"):
        nshot_space.check_data(nshot.plan("quick", shots="10"), path)


def test_a_bad_file_is_refused_before_ray_starts(tmp_path):
    path = bombs.npz(tmp_path / "bomb.npz", {"X": ((2**31, 1000, 4, 4), "f4", 1000), "y": ((2,), "i8", None),
                                            "classes": ((3,), "U4", None)})
    with pytest.raises(InputError, match=r"^materials file bomb.npz: y must have shape \(2147483648,\)"):
        nshot_space.check_data(nshot.plan("quick"), path)
    mat = tmp_path / "set.mat"  # a missing file is the sweep's own error; a .mat is read too
    nshot_space.check_data(nshot.plan("quick"), tmp_path / "missing.npz")
    bombs.mat(mat, {"y": np.zeros(3), "classes": np.array(["a", "b", "c"])}, {"X": ((3, 1000, 4, 4), None)})
    with pytest.raises(InputError, match=r"^--shots 5 is too large: set.mat holds 3 samples"):
        nshot_space.check_data(nshot.plan("quick", shots="5"), mat)
