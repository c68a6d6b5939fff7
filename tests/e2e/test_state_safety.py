"""A real search sweep's state folders: the markers a sweep run
by Ray Tune writes, and its real layout, which --overwrite deletes whole and only with it."""

from mlflow.tracking import MlflowClient

from tactile_tune.orchestrator import state_folder
from tactile_tune.orchestrator.sweep import _discard
from tactile_tune.tracking import store


def test_a_search_sweeps_two_folders_are_its_own_and_go_with_it(cli, ray_address, tmp_path):
    args = ["run", "glove_grid", "--profile", "smoke", "--search", "optuna", "--trials", "2", "--name", "s"]
    result = cli(*args)
    assert result.exit_code == 0, result.output
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    client = MlflowClient(uri)
    exp_id = client.get_experiment_by_name("glove_grid").experiment_id
    parent = store.find_parent(client, exp_id, "s")
    st = tmp_path / "ray_results"
    marks = {f: state_folder.read(str(st), f) for f in ("s", "s-best")}
    assert {f: (m.folder, m.sweep, m.space, m.parent, m.phase, m.created) for f, m in marks.items()} == {
        "s": ("s", "s", "glove_grid", parent.info.run_id, "trials", True),
        "s-best": ("s-best", "s", "glove_grid", parent.info.run_id, "best", True),
    }
    # Everything Ray Tune and the trainables wrote is of the layout --overwrite deletes.
    for f in ("s", "s-best"):
        written = {p.relative_to(st / f).as_posix() for p in (st / f).rglob("*")}
        assert written and set(state_folder.owned_entries(str(st), f)) == written | {""}

    refused = cli(*args, "--overwrite")  # in a script, without --yes: says what, discards nothing
    assert refused.exit_code == 2
    assert f"to MLflow's trash; {st / 's'}; {st / 's-best'}. In a script, add --yes" in refused.stderr
    assert (st / "s" / "tuner.pkl").is_file() and (st / "s-best" / "tuner.pkl").is_file()

    kids = store.children(client, exp_id, parent.info.run_id)
    _discard(client, exp_id, parent, str(st), "s", "glove_grid", uri, tmp_path / ".tactile_tune")
    assert sorted(p.name for p in st.iterdir()) == []
    assert all(client.get_run(r.info.run_id).info.lifecycle_stage == "deleted" for r in [parent, *kids])
