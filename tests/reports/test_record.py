"""reports/record.py on a small sqlite store (tests/recorded_store.py): finding a sweep, what
it counts, and its artifacts where the store was copied elsewhere."""

import json
import shutil

import pytest

from tactile_tune.errors import InputError
from tactile_tune.reports.record import open_sweep, record_of, sweep_status, usable
from tests.recorded_store import copy_of, glove_store, per_class_of


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    """Two sweeps of two values and two repeats each; built once (the slow part)."""
    d = tmp_path_factory.mktemp("record") / "store"
    return glove_store(d, {"first": ("lr", ["0.1", "0.01"]), "second": ("nframes", ["1", "2"])})


@pytest.fixture
def store(pristine, tmp_path):
    """A copy of the store for a test to edit (its runs' artifacts stay in the pristine one's mlruns/)."""
    shutil.copytree(pristine.path, tmp_path / "store")
    return copy_of(pristine, tmp_path / "store")


def test_a_sweep_is_found_by_name_or_as_the_latest_of_its_space(pristine):
    store = pristine
    with open_sweep(store.uri, "first") as rec:
        assert rec.name == "first" and rec.space == "glove_grid" and rec.exp_name == "glove_grid"
        assert rec.parent.info.run_id == store.parents["first"]
        assert len(rec.runs) == 4 and rec.synthetic
    with open_sweep(store.uri, space="glove_grid") as rec:
        assert rec.name == "second"  # started last
    again = record_of(store.uri, store.client, store.parents["first"])
    assert {r.info.run_id for r in again.runs} == {r.info.run_id for r in open_sweep(store.uri, "first").runs}


def test_an_unknown_sweep_names_the_known_ones(pristine, tmp_path):
    store = pristine
    with pytest.raises(InputError, match=r"no sweep named 'nope' .*; known: second, first$"):
        open_sweep(store.uri, "nope")
    with pytest.raises(InputError, match="no sweep of nshot in .*; run `tactile-tune run nshot` first"):
        open_sweep(store.uri, space="nshot")
    with pytest.raises(InputError, match="a sweep name has no quotes"):
        open_sweep(store.uri, "x' or '1'='1")  # it would go into MLflow's filter string
    with pytest.raises(InputError, match="no MLflow store at"):
        open_sweep(f"sqlite:///{tmp_path / 'none.db'}", "first")
    assert not (tmp_path / "none.db").exists()  # looking did not create one


def test_counts_state_and_what_is_finished(store):
    client = store.client
    rec = open_sweep(store.uri, "first")
    crashed, running = rec.runs[0], rec.runs[1]
    client.set_tag(crashed.info.run_id, "tactile_tune.outcome", "crashed")
    client.set_tag(crashed.info.run_id, "tactile_tune.error", "RuntimeError: boom")
    client.set_terminated(crashed.info.run_id, "FAILED")
    client.update_run(running.info.run_id, "RUNNING")
    client.set_tag(store.parents["first"], "tactile_tune.trials", "5")  # one never started
    client.set_tag(store.parents["first"], "tactile_tune.state", "interrupted")
    rec = open_sweep(store.uri, "first")
    assert rec.counts() == {"finished": 2, "failed": 1, "running": 1, "pending": 1, "total": 5}
    assert rec.state == "interrupted"
    assert len(rec.finished) == 2 and all(usable(r) for r in rec.finished)
    status = sweep_status(store.uri, "first")
    assert status["errors"] == {crashed.data.tags["tactile_tune.trial_key"]: "RuntimeError: boom"}
    assert (status["space"], status["profile"], status["data"], status["state"]) == (
        "glove_grid",
        "smoke",
        "synthetic",
        "interrupted",
    )


@pytest.mark.parametrize("outcome", ["crashed", "diverged", "stopped"])
def test_a_finished_run_without_a_result_is_not_usable(store, outcome):
    run = open_sweep(store.uri, "first").runs[0]
    store.client.set_tag(run.info.run_id, "tactile_tune.outcome", outcome)
    run = store.client.get_run(run.info.run_id)
    assert run.info.status == "FINISHED" and not usable(run)


def test_a_copied_store_reads_its_artifacts_from_its_own_mlruns(pristine, tmp_path):
    moved = tmp_path / "moved"
    shutil.copytree(pristine.path, moved)
    away = pristine.path.with_name("away")
    pristine.path.rename(away)  # the original is gone: only the copy can answer
    try:
        with open_sweep(f"sqlite:///{moved / 'mlflow.db'}", "first") as rec:
            run = rec.runs[0]
            assert rec.relocated(run)
            path = rec.artifact(run, "per_class.json")
            assert moved in path.parents and path.is_file()
            with pytest.raises(InputError, match=f"run {run.info.run_id} has no artifact 'nothing.json'"):
                rec.artifact(run, "nothing.json")
    finally:
        away.rename(pristine.path)


def test_an_artifact_in_place_is_read_where_it_is(pristine):
    store = pristine
    with open_sweep(store.uri, "first") as rec:
        run = rec.runs[0]
        assert not rec.relocated(run)
        path = rec.artifact(run, "per_class.json")
        assert store.path in path.parents
        assert json.loads(path.read_text()) == per_class_of(store, run.info.run_id)
