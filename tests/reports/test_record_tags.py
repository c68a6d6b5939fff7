"""A hand-edited or damaged count tag on a sweep's parent run (``tactile_tune.trials``) is one
line of bad input for every read command, never a traceback (issue 32, finding 12). The store
is a real sqlite ``mlflow.db``, written with MLflow's own client as a sweep writes it."""

import pytest
from click.testing import CliRunner
from mlflow.tracking import MlflowClient

from tactile_tune.cli import main

DAMAGED = ["abc", "-3", "2.5", ""]


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """Sweep ``s<i>`` with the damaged count ``DAMAGED[i]``, and ``good`` with a sound one."""
    d = tmp_path_factory.mktemp("record-tags")
    uri = f"sqlite:///{d / 'mlflow.db'}"
    client = MlflowClient(uri)
    exp = client.create_experiment("nshot", artifact_location=str(d / "mlruns"))
    for name, trials in [*((f"s{i}", t) for i, t in enumerate(DAMAGED)), ("good", "2")]:
        tags = {"tactile_tune.role": "sweep", "tactile_tune.sweep": name, "tactile_tune.space": "nshot"}
        parent = client.create_run(exp, run_name=name, tags={**tags, "tactile_tune.trials": trials})
        client.set_terminated(parent.info.run_id)
    return uri


@pytest.mark.parametrize("i", range(len(DAMAGED)), ids=DAMAGED)
@pytest.mark.parametrize(
    "command",
    [("status", "{s}"), ("report", "nshot", "--sweep", "{s}", "--no-log"), ("compare", "good", "{s}")],
    ids=lambda c: c[0],
)
def test_a_damaged_trials_tag_is_one_line_for_every_read_command(store, tmp_path, monkeypatch, command, i):
    monkeypatch.chdir(tmp_path)
    args = [a.format(s=f"s{i}") for a in command]
    r = CliRunner().invoke(main, [*args, "--tracking-uri", store])
    assert r.exit_code == 2, (r.output, r.exception)
    why = f"its tag tactile_tune.trials is {DAMAGED[i]!r}, not a count"
    assert r.stderr == f"error: sweep s{i}'s record is damaged: {why}\n"
    assert list(tmp_path.iterdir()) == []  # refused before anything is written
