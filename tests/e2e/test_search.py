"""Optuna + ASHA, user YAML spaces and rerun, end to end on the shared local Ray."""

import json
import os
import signal
import subprocess
import sys
from collections import Counter

import optuna
import pytest
from mlflow.tracking import MlflowClient

from tests.e2e.helpers import interrupt_when

SEARCH = [
    "run",
    "glove_grid",
    "--profile",
    "smoke",
    "--search",
    "optuna",
    "--trials",
    "4",
    "--scheduler",
    "asha",
    "--set",
    "epochs=2",
    "--set",
    "repeats=2",
    "--max-concurrent",
    "2",
]


def _start(tmp_path, ray_address, *extra):
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true", "RAY_USAGE_STATS_ENABLED": "0"}
    return subprocess.Popen(
        [sys.executable, "-m", "tactile_tune.cli", *SEARCH, "--name", "opt", "--address", ray_address, *extra],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _runs(tmp_path, role):
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp = client.get_experiment_by_name("glove_grid")
    return client, exp.experiment_id, client.search_runs([exp.experiment_id], f"tags.`tactile_tune.role` = '{role}'")


def test_an_interrupted_optuna_asha_search_resumes_without_duplicates(tmp_path, ray_address, data_cache):
    (tmp_path / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    out = interrupt_when(_start(tmp_path, ray_address), tmp_path / "mlflow.db", signal.SIGINT)
    assert "Resume with:" in out, out
    again = _start(tmp_path, ray_address, "--resume")
    text = again.communicate(timeout=400)[0]
    assert again.returncode == 0, text
    assert "6 of 6 trials finished" in text  # 4 searched + the best configuration twice

    client, exp, kids = _runs(tmp_path, "trial")
    keys = Counter(k.data.tags["tactile_tune.trial_key"] for k in kids)
    assert len(kids) == 6 and set(keys.values()) == {1}
    search = [k for k in kids if k.data.tags["tactile_tune.study"] == "search"]
    best = [k for k in kids if k.data.tags["tactile_tune.study"] == "best"]
    assert len(search) == 4 and len(best) == 2
    assert len({k.data.params["seed"] for k in search + best}) == 6  # no two share a seed
    for k in search:
        outcome, steps = (
            k.data.tags["tactile_tune.outcome"],
            sorted(m.step for m in client.get_metric_history(k.info.run_id, "val_top1")),
        )
        assert k.info.status == "FINISHED"  # stopped early is a result, not a failure
        assert (outcome, steps) in [("completed", [1, 2]), ("stopped", [1])], (outcome, steps)
    # The best of the completed searched trials, repeated with fresh seeds.
    winner = max(
        (k for k in search if k.data.tags["tactile_tune.outcome"] == "completed"),
        key=lambda k: k.data.metrics["val_top1"],
    )
    won = json.loads(winner.data.tags["tactile_tune.config"])
    for k in best:
        cfg = json.loads(k.data.tags["tactile_tune.config"])
        assert {p: cfg[p] for p in won["searched"]} == {p: won[p] for p in won["searched"]}

    # The Optuna study persisted beside the data: resumed, not restarted.
    study = optuna.load_study(study_name="opt", storage=f"sqlite:///{data_cache / 'optuna' / 'opt.db'}")
    assert len(study.trials) == 4

    parent = _runs(tmp_path, "sweep")[2][0]
    assert json.loads(parent.data.tags["tactile_tune.search"])["scheduler"] == "asha"
    images = {a.path for a in client.list_artifacts(parent.info.run_id, "report/images")}
    assert (
        "report/images/optuna_history.png" in images
        or sum(k.data.tags["tactile_tune.outcome"] == "completed" for k in search) < 2
    )
    md = open(client.download_artifacts(parent.info.run_id, "report/report.md", str(tmp_path))).read()
    assert "## Search: the best configuration, repeated" in md and "paper: optimised (Table 1)" in md


SPACE = """\
trainable: glove
name: small
profile: smoke
repeats: 1
fixed: {epochs: 1, n_frames: 1}
grid:
  lr: [0.001, 0.01]
"""


def test_a_user_yaml_space_runs_is_recorded_and_a_trial_reruns_exactly(cli, ray_address, tmp_path):
    (tmp_path / "my_space.yaml").write_text(SPACE)
    result = cli("run", "my_space.yaml")
    assert result.exit_code == 0, result.output
    assert "2 of 2 trials finished" in result.output
    client, exp, kids = _runs(tmp_path, "trial")
    assert sorted(k.data.tags["tactile_tune.trial_key"] for k in kids) == [
        "glove_grid/small/lr=0.001/repeat=0",
        "glove_grid/small/lr=0.01/repeat=0",
    ]
    assert {k.data.params["epochs"] for k in kids} == {"1"}
    parent = _runs(tmp_path, "sweep")[2][0]
    assert parent.info.run_name == "glove_grid-small-smoke"
    local = client.download_artifacts(parent.info.run_id, "space.yaml", str(tmp_path / "dl"))
    assert open(local).read() == SPACE  # the sweep can be rerun from its record
    md = open(client.download_artifacts(parent.info.run_id, "report/report.md", str(tmp_path))).read()
    assert "## Study small" in md

    again = cli("rerun", kids[0].info.run_id)
    assert again.exit_code == 0, again.output
    assert "reproduced:" in again.output and "test_top1" in again.output

    # A trial recorded before the glove protocol changed (its config has no protocol): refused.
    config = json.loads(kids[1].data.tags["tactile_tune.config"])
    assert config["protocol"] == 2
    del config["protocol"]
    client.set_tag(kids[1].info.run_id, "tactile_tune.config", json.dumps(config))
    old = cli("rerun", kids[1].info.run_id)
    assert old.exit_code == 2, old.output
    lines = old.output.strip().splitlines()
    assert len(lines) == 1 and "recorded under glove protocol 1" in lines[0] and "7x7/2 stem" in lines[0]


@pytest.mark.parametrize(
    "text, message",
    [
        (SPACE + "colour: blue\n", "unknown key 'colour' in bad.yaml"),
        (SPACE.replace("repeats: 1", "repeats: two"), "'repeats' in bad.yaml must be an integer"),
        (SPACE.replace("  lr: [0.001, 0.01]", "  lr: []"), "grid values of 'lr' in bad.yaml must be a non-empty list"),
        ("trainable: glove\ngrid: {}\n", "the grid in bad.yaml is empty"),
        (SPACE.replace("0.001", "fast"), "bad value for lr: 'fast' is not float"),
        (SPACE.replace("trainable: glove", "trainable: svm"), "unknown trainable 'svm'"),
        ("trainable: glove\ngrid: [1, 2\n", "bad YAML in bad.yaml"),
        ("trainable: glove\nsearch: {lr: {loguniform: [0, 1]}}\ntrials: 3\n", "bad loguniform bounds"),
        ("trainable: glove\nsearch: {lr: {gaussian: [0, 1]}}\ntrials: 3\n", "unknown distribution 'gaussian'"),
    ],
)
def test_bad_space_files_are_one_line_errors(cli, tmp_path, text, message):
    (tmp_path / "bad.yaml").write_text(text)
    result = cli("run", "bad.yaml")
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], result.output
    assert not (tmp_path / "mlflow.db").exists() and not (tmp_path / "ray_results").exists()
