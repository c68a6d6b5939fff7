"""Data files that load but cannot carry a protocol, through the real command line.

Before the partition checks, a STAG file whose recordings were all in the training split
started a sweep whose every trial failed in scoring (``torch.cat(): expected a non-empty list
of Tensors``), with a traceback, Ray's retries and exit 1; and a material set of 7 classes left
each split one knowledge class, on which the Siamese twin fails in its first batch.  Both are
bad input now: one line, exit 2, nothing written.
"""

import os

import numpy as np
import scipy.io

from tactile_tune.data.glove_synth import generate


def _refused(cli, tmp_path, args, message):
    before = set(os.listdir(tmp_path))
    result = cli(*args)
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert lines == [f"error: {message}"], result.stderr
    assert "Traceback" not in result.output
    assert set(os.listdir(tmp_path)) == before  # no mlflow.db, no ray_results, nothing


def test_a_glove_file_without_test_recordings_is_refused_before_any_trial(cli, tmp_path_factory, tmp_path):
    path = tmp_path_factory.mktemp("stag") / "metadata.mat"
    generate(path, seed=0, frames_per_recording=24)
    fields = scipy.io.loadmat(path)
    fields = {k: v for k, v in fields.items() if not k.startswith("__")}
    fields["splitId"] = np.zeros_like(fields["splitId"])  # every recording in the training split
    scipy.io.savemat(path, fields, do_compression=True)
    _refused(
        cli,
        tmp_path,
        ["run", "glove_grid", "--profile", "smoke", "--study", "lr", "--data", str(path)],
        "data file metadata.mat: split by_recording leaves the test partition without a balanced frame "
        "(no recording has splitId 'test')",
    )


def test_a_material_set_with_one_knowledge_class_per_split_is_refused(cli, tmp_path_factory, tmp_path):
    path = tmp_path_factory.mktemp("materials") / "seven.npz"
    rng = np.random.default_rng(0)
    np.savez(
        path,
        X=rng.uniform(0, 50, (7 * 12, 64, 4, 4)).astype(np.float32),
        y=np.repeat(np.arange(7), 12),
        classes=np.array([f"m{i}" for i in range(7)]),
    )
    _refused(
        cli,
        tmp_path,
        ["run", "nshot", "--profile", "smoke", "--data", str(path)],
        "the data has 7 classes; n-shot needs at least 8 (6 task and 2 knowledge classes per split)",
    )
