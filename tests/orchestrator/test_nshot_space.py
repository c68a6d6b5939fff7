"""--shots against the data: refused from the file's headers, before its data is read and before Ray starts."""

import numpy as np
import pytest

from tactile_tune.errors import InputError
from tactile_tune.orchestrator import nshot_space
from tactile_tune.search_spaces import nshot
from tests.data import bombs


def test_shots_beyond_a_files_declared_samples_are_refused_from_its_headers(tmp_path):
    # 70 samples of at least 7 classes: the smallest class has at most 10, so n <= 9.
    path = bombs.npz(
        tmp_path / "set.npz",
        {"X": ((70, 1000, 4, 4), "f4", None), "y": ((70,), "i8", None), "classes": ((7,), "U4", None)},
    )
    nshot_space.check_data(nshot.plan("quick", shots="1,9", study="transfer"), path)
    with pytest.raises(
        InputError,
        match=r"^--shots 10 is too large: set.npz holds 70 samples of at least 7 "
        r"classes, so n can be at most 9$",
    ):
        nshot_space.check_data(nshot.plan("quick", shots="10", study="transfer"), path)
    # The efficiency study's n = 80, named as such, with the way round it.
    with pytest.raises(
        InputError, match=r"^the efficiency study's n 80 is too large: .* --study transfer runs without"
    ):
        nshot_space.check_data(nshot.plan("quick", shots="1,9"), path)


def test_a_bad_file_is_refused_before_ray_starts(tmp_path):
    path = bombs.npz(
        tmp_path / "bomb.npz",
        {"X": ((2**31, 1000, 4, 4), "f4", 1000), "y": ((2,), "i8", None), "classes": ((3,), "U4", None)},
    )
    with pytest.raises(InputError, match=r"^materials file bomb.npz: y must have shape \(2147483648,\)"):
        nshot_space.check_data(nshot.plan("quick"), path)
    mat = tmp_path / "set.mat"  # a missing file is the sweep's own error; a .mat is read too
    nshot_space.check_data(nshot.plan("quick"), tmp_path / "missing.npz")
    bombs.mat(mat, {"y": np.zeros(3), "classes": np.array(["a", "b", "c"])}, {"X": ((3, 1000, 4, 4), None)})
    with pytest.raises(InputError, match=r"^--shots 5 is too large: set.mat holds 3 samples"):
        nshot_space.check_data(nshot.plan("quick", shots="5", study="transfer"), mat)
