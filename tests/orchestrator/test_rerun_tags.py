"""``rerun`` checks every value it reads back from a recorded tag as the command line's checks
would: nshot's ``split``, ``shots``, ``runs`` and ``methods``, the sweep's
``options`` and ``profile``. A damaged or hand-edited value is one line, exit 2, before any data
is made or Ray starts. The store is a real sqlite ``mlflow.db``; the command is the real CLI."""

import json

import pytest
from click.testing import CliRunner
from mlflow.tracking import MlflowClient

from tactile_tune.cli import main
from tactile_tune.orchestrator import rerun as rerun_module
from tactile_tune.search_spaces import glove_grid, nshot, nshot_search

PLAN = nshot.plan("smoke")
TRIAL = {**PLAN.trials[0].config, "key": PLAN.trials[0].key, "run_name": PLAN.trials[0].run_name}
OPTIONS = PLAN.options
CONFIG = "tactile_tune.config"
DAMAGED_CONFIG = f"recorded config ({CONFIG}) is damaged"

# (name, config edits, parent tag edits, the error after "error: ")
CASES = [
    ("runs 1e9", {"runs": 1e9}, {}, f"{DAMAGED_CONFIG}: runs=1000000000.0 is not int"),
    ("runs 10**9", {"runs": 10**9}, {}, f"{DAMAGED_CONFIG}: runs=1000000000 is out of range: must be <= 1000"),
    ("runs 0", {"runs": 0}, {}, f"{DAMAGED_CONFIG}: runs=0 is out of range: must be >= 1"),
    ("split 99999", {"split": 99999}, {}, f"{DAMAGED_CONFIG}: split=99999 is out of range: must be <= 999"),
    ("split -1", {"split": -1}, {}, f"{DAMAGED_CONFIG}: split=-1 is out of range: must be >= 0"),
    ("split text", {"split": "0"}, {}, f"{DAMAGED_CONFIG}: split='0' is not int"),
    ("shots 0", {"shots": [0, 1]}, {}, f"{DAMAGED_CONFIG}: shots=[0, 1] is out of range: every n must be >= 1"),
    ("shots text", {"shots": "1,2"}, {}, f"{DAMAGED_CONFIG}: shots='1,2' is not a list of integers"),
    ("shots empty", {"shots": []}, {}, f"{DAMAGED_CONFIG}: shots=[] is not a list of integers"),
    (
        "shots many",
        {"shots": list(range(1, 1003))},
        {},
        f"{DAMAGED_CONFIG}: shots=[1, 2, 3, 4, 5, 6, ...] has more than 1000 values",
    ),
    ("methods unknown", {"methods": ["OL-max"]}, {}, f"{DAMAGED_CONFIG}: unknown method 'OL-max'; known: "),
    ("methods text", {"methods": "NN"}, {}, f"{DAMAGED_CONFIG}: methods='NN' is not a list of method names"),
    ("methods empty", {"methods": []}, {}, f"{DAMAGED_CONFIG}: methods=[] is not a list of method names"),
    (
        "options a list",
        {},
        {"tactile_tune.options": "[1, 2]"},
        "the sweep of run {run} has a damaged options tag (tactile_tune.options): it is not a JSON object",
    ),
    (
        "options samples",
        {},
        {"tactile_tune.options": json.dumps({**OPTIONS, "samples_per_class": 10**9})},
        "the sweep of run {run} has a damaged options tag (tactile_tune.options): "
        "samples_per_class=1000000000, but its profile smoke has 12",
    ),
    (
        "profile",
        {},
        {"tactile_tune.profile": "huge"},
        "the sweep of run {run} has a damaged profile tag (tactile_tune.profile): unknown profile 'huge'; known: ",
    ),
]


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """One sweep's parent run per case, with one trial run each: {case name: trial run id}."""
    d = tmp_path_factory.mktemp("rerun-tags")
    uri = f"sqlite:///{d / 'mlflow.db'}"
    client = MlflowClient(uri)
    exp = client.create_experiment("nshot", artifact_location=str(d / "mlruns"))
    ids = {}
    for name, config, parent_tags, _ in CASES:
        tags = {
            "tactile_tune.role": "sweep",
            "tactile_tune.sweep": name.replace(" ", "-"),
            "tactile_tune.space": "nshot",
            "tactile_tune.profile": "smoke",
            "tactile_tune.data": "synthetic",
            "tactile_tune.options": json.dumps(OPTIONS),
            **parent_tags,
        }
        parent = client.create_run(exp, run_name=name, tags=tags).info.run_id
        config = json.dumps({**TRIAL, **config})
        trial_tags = {"tactile_tune.role": "trial", "mlflow.parentRunId": parent, CONFIG: config}
        trial = client.create_run(exp, run_name="split 0", tags=trial_tags).info.run_id
        for run in (trial, parent):
            client.set_terminated(run)
        ids[name] = trial
    return uri, ids


@pytest.mark.parametrize("name, message", [(c[0], c[3]) for c in CASES], ids=[c[0] for c in CASES])
def test_a_damaged_recorded_value_is_one_line_before_anything_runs(store, tmp_path, monkeypatch, name, message):
    from tactile_tune.orchestrator import ray_session

    uri, ids = store
    monkeypatch.chdir(tmp_path)
    # Whether the rerun reached Ray: a spy on the one way it connects (imported at call time).
    # Not ray.is_initialized(): in a whole test session another test's Ray may be up already.
    connects = []
    monkeypatch.setattr(ray_session, "connect", lambda *a, **k: connects.append(a) or "127.0.0.1:1")
    r = CliRunner().invoke(main, ["rerun", ids[name], "--tracking-uri", uri])
    assert r.exit_code == 2, (r.output, r.exception)
    expected = f"error: run {ids[name]}'s {message}" if message.startswith("recorded") else "error: " + message
    assert r.stderr.startswith(expected.format(run=ids[name])) and r.stderr.count("\n") == 1, r.stderr
    assert list(tmp_path.iterdir()) == [] and connects == []  # no data made, no Ray


@pytest.mark.parametrize("study", ["transfer", "efficiency"])
def test_the_trials_a_plan_records_pass_the_checks(study):
    trial = next(t for t in PLAN.trials if t.study == study)
    spec = {**trial.config, "key": trial.key, "run_name": trial.run_name}
    assert rerun_module._recorded_config("trial", json.dumps(spec), "nshot") == spec
    rerun_module._check_options("trial", dict(PLAN.options), rerun_module.get_space("nshot"), "smoke", spec)


def test_a_glove_sweeps_options_pass_the_checks():
    plan = glove_grid.plan("lr", "smoke", {"split": "random_712", "normalization": "paper"})
    spec = {**plan.trials[0].config, "key": plan.trials[0].key, "run_name": plan.trials[0].run_name}
    options = json.loads(json.dumps(plan.options))  # as the tag holds them
    assert rerun_module._check_options("trial", options, rerun_module.get_space("glove_grid"), "smoke", spec) == options
    with pytest.raises(Exception, match="damaged options tag .*: unknown normalization 'linear'"):
        bad = {**options, "normalization": "linear"}
        rerun_module._check_options("trial", bad, rerun_module.get_space("glove_grid"), "smoke", spec)


def test_a_search_trial_passes_and_its_method_is_checked():
    plan = nshot_search.search_plan("smoke", {"method": "OL-mean"}, 1, 2, "tpe", "fifo")
    spec = {**plan.search.base, "key": "nshot/search", "run_name": "search", "repeat": 0, "seed": 0, "study": "search"}
    rerun_module._recorded_config("trial", json.dumps(spec), "nshot")
    with pytest.raises(Exception, match=r"is damaged: method='OL-max' is not one of the methods with knobs"):
        rerun_module._recorded_config("trial", json.dumps({**spec, "method": "OL-max"}), "nshot")
