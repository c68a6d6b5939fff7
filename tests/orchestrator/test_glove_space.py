"""orchestrator/glove_space.py's prepare(), without Ray: what a glove sweep records as its data
comes from the data it was given (the check the e2e test of a real-format file makes after a
whole sweep, pushed down)."""

import pytest

from tactile_tune.data.glove_synth import generate
from tactile_tune.errors import InputError
from tactile_tune.orchestrator.glove_space import prepare
from tactile_tune.search_spaces.glove_grid import plan


@pytest.fixture(scope="module")
def smoke():
    return plan("lr", "smoke", {})


def test_a_real_format_file_is_the_sweeps_data_tag_and_names_its_datasets(smoke, tmp_path):
    path = tmp_path / "metadata.mat"
    generate(path, seed=3, frames_per_recording=24)  # the real STAG format, written here
    prepared = prepare(smoke, path, tmp_path / "cache")
    assert prepared.data_tag == "metadata.mat"
    names = [d["name"] for d in prepared.artifact_hook.datasets]
    assert names == ["glove-metadata-train", "glove-metadata-val", "glove-metadata-test"]
    assert all(d["source"] == {"path": str(path.resolve())} for d in prepared.artifact_hook.datasets)


def test_no_file_is_synthetic_data(smoke, tmp_path):
    prepared = prepare(smoke, None, tmp_path / "cache")
    assert prepared.data_tag == "synthetic"
    assert {d["source"]["synthetic"]["generator"] for d in prepared.artifact_hook.datasets} == {"glove_synth"}


def test_a_file_that_is_not_a_stag_mat_file_is_refused(smoke, tmp_path):
    (tmp_path / "data.csv").write_text("a,b\n")
    with pytest.raises(InputError, match="glove data must be a STAG metadata .mat file"):
        prepare(smoke, tmp_path / "data.csv", tmp_path / "cache")
    assert not (tmp_path / "cache").exists()  # refused before anything was written
