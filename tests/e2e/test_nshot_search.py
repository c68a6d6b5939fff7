"""``tactile-tune run nshot --search optuna --set method=OL-mean`` end to end, resumed, and refused."""

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from collections import Counter

import optuna
import pytest
from mlflow.tracking import MlflowClient

SEARCH = [
    "run",
    "nshot",
    "--profile",
    "smoke",
    "--search",
    "optuna",
    "--trials",
    "3",
    "--set",
    "method=OL-mean",
    "--max-concurrent",
    "2",
]


def _kids(tmp_path):
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp = client.get_experiment_by_name("nshot")
    runs = client.search_runs([exp.experiment_id])
    return (
        client,
        [r for r in runs if r.data.tags["tactile_tune.role"] == "sweep"],
        [r for r in runs if r.data.tags["tactile_tune.role"] == "trial"],
    )


def test_an_nshot_search_records_its_trials_confirms_the_best_and_resumes(cli, ray_address, tmp_path, data_cache):
    result = cli(*SEARCH, "--address", ray_address)
    assert result.exit_code == 0, result.output
    assert "5 of 5 trials finished" in result.output  # 3 searched + 2 confirmation splits

    client, parents, kids = _kids(tmp_path)
    assert len(parents) == 1 and parents[0].info.run_name == "nshot-search-OL-mean-smoke"
    parent = parents[0]
    assert json.loads(parent.data.tags["tactile_tune.search"])["metric"] == "val_acc"
    search = [k for k in kids if k.data.tags["tactile_tune.study"] == "search-OL-mean"]
    best = [k for k in kids if k.data.tags["tactile_tune.study"] == "best"]
    assert len(search) == 3 and len(best) == 2
    keys = [k.data.tags["tactile_tune.trial_key"] for k in search]
    assert len(set(keys)) == 3 and all(k.startswith("nshot/search/") for k in keys)
    for k in search:
        m, cfg = k.data.metrics, json.loads(k.data.tags["tactile_tune.config"])
        assert k.info.status == "FINISHED" and k.data.tags["tactile_tune.outcome"] == "completed"
        assert cfg["key"] == k.data.tags["tactile_tune.trial_key"] == f"nshot/search/{cfg['key'].split('/')[-1]}"
        assert 0.0 <= m["val_acc"] <= 1.0
        assert m["val_acc"] == pytest.approx((m["val_acc_1shot"] + m["val_acc_2shot"]) / 2)
        assert 5 <= int(k.data.params["steps"]) <= 80 and 1e-2 <= float(k.data.params["s"]) <= 1e4
        assert not any(name.startswith("acc_") for name in m)  # no protocol (task-class) metric
    assert len({(k.data.params["steps"], k.data.params["s"]) for k in search}) == 3

    # The confirmation: the winner's knobs beside the defaults, on the splits' task classes.
    winner = json.loads(max(search, key=lambda k: k.data.metrics["val_acc"]).data.tags["tactile_tune.config"])
    assert sorted(k.data.tags["tactile_tune.trial_key"] for k in best) == ["nshot/best/split=0", "nshot/best/split=1"]
    for k in best:
        cfg = json.loads(k.data.tags["tactile_tune.config"])
        assert cfg["tuned"] == {"OL-mean": {"steps": winner["steps"], "s": winner["s"]}}
        for n in (1, 2):
            assert 0.0 <= k.data.metrics[f"acc_OL-mean_{n}shot"] <= 1.0
            assert 0.0 <= k.data.metrics[f"acc_OL-mean-tuned_{n}shot"] <= 1.0
        assert len(k.data.tags["tactile_tune.task_classes"].split(",")) == 6
    md = open(client.download_artifacts(parent.info.run_id, "report/report.md", str(tmp_path))).read()
    assert "## Search: every suggested configuration" in md
    assert "## Search: OL-mean's best knobs against its defaults" in md and "| OL-mean-tuned |" in md

    storage = f"sqlite:///{data_cache / 'optuna' / 'nshot-search-OL-mean-smoke.db'}"
    assert len(optuna.load_study(study_name="nshot-search-OL-mean-smoke", storage=storage).trials) == 3

    # A resume continues the same study and records nothing twice.
    again = cli(*SEARCH, "--address", ray_address, "--resume")
    assert again.exit_code == 0, again.output
    assert "5 of 5 trials finished" in again.output
    _, parents2, kids2 = _kids(tmp_path)
    assert len(parents2) == 1
    assert Counter(k.data.tags["tactile_tune.trial_key"] for k in kids2) == Counter(
        k.data.tags["tactile_tune.trial_key"] for k in kids
    )
    assert {k.info.run_id: k.info.end_time for k in kids2} == {k.info.run_id: k.info.end_time for k in kids}
    assert len(optuna.load_study(study_name="nshot-search-OL-mean-smoke", storage=storage).trials) == 3

    # A searched trial reruns exactly from its record (the inner network comes from the cache).
    rerun = cli("rerun", search[0].info.run_id)
    assert rerun.exit_code == 0, rerun.output
    assert "reproduced:" in rerun.output and "val_acc" in rerun.output


def _trial_runs(db):
    """(finished trial runs, trial runs) straight from the store."""
    if not db.exists():
        return 0, 0
    con = sqlite3.connect(db)
    try:
        rows = con.execute(
            "select r.status from runs r join tags t on r.run_uuid = t.run_uuid "
            "where t.key = 'tactile_tune.role' and t.value = 'trial'"
        ).fetchall()
        return sum(s == "FINISHED" for (s,) in rows), len(rows)
    except sqlite3.OperationalError:
        return 0, 0
    finally:
        con.close()


def test_an_interrupted_nshot_search_resumes_the_same_study_without_duplicates(tmp_path, ray_address, data_cache):
    """OL-FCL with long fine-tuning (seconds a trial), one at a time, interrupted mid-search."""
    (tmp_path / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    args = [
        sys.executable,
        "-m",
        "tactile_tune.cli",
        "run",
        "nshot",
        "--profile",
        "smoke",
        "--search",
        "optuna",
        "--trials",
        "3",
        "--set",
        "method=OL-FCL",
        "--set",
        "finetune_steps=1000",
        "--max-concurrent",
        "1",
        "--splits",
        "1",
        "--name",
        "fcl",
        "--address",
        ray_address,
    ]
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true", "RAY_USAGE_STATS_ENABLED": "0"}

    def start(*extra):
        return subprocess.Popen(
            [*args, *extra], cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )

    proc, t0 = start(), time.monotonic()
    while True:
        fin, made = _trial_runs(tmp_path / "mlflow.db")
        if fin >= 1 and made > fin:  # one searched trial recorded, the next one running
            proc.send_signal(signal.SIGINT)
            break
        if proc.poll() is not None or time.monotonic() - t0 > 240:
            proc.kill()
            pytest.fail("the search was not interrupted mid-way:\n" + proc.communicate()[0])
        time.sleep(0.2)
    out = proc.communicate(timeout=120)[0]
    assert "Resume with:" in out, out
    _, _, before = _kids(tmp_path)
    assert 1 <= len(before) < 4

    again = start("--resume")
    text = again.communicate(timeout=400)[0]
    assert again.returncode == 0, text
    assert "4 of 4 trials finished" in text
    _, _, kids = _kids(tmp_path)
    keys = Counter(k.data.tags["tactile_tune.trial_key"] for k in kids)
    assert len(kids) == 4 and set(keys.values()) == {1}
    assert sum(k.startswith("nshot/search/") for k in keys) == 3 and "nshot/best/split=0" in keys
    assert all(k.info.status == "FINISHED" for k in kids)
    finished_before = {k.info.run_id: k.info.end_time for k in before if k.info.status == "FINISHED"}
    assert {k.info.run_id: k.info.end_time for k in kids if k.info.run_id in finished_before} == finished_before
    study = optuna.load_study(study_name="fcl", storage=f"sqlite:///{data_cache / 'optuna' / 'fcl.db'}")
    assert len(study.trials) == 3  # continued, not restarted


CASES = [
    (
        [],
        "nshot --search optuna needs --set method=NAME, one of the methods with knobs: NK, OL-FCL, OL, OL-opt, OL-mean",
    ),
    (["--set", "method=OL-max"], "unknown method 'OL-max'; methods with knobs to search: NK"),
    (["--set", "method=Siamese"], "method Siamese has no knobs to search; methods with knobs: NK"),
    (["--set", "method=OL-mean", "--scheduler", "asha"], "--scheduler asha does not apply to nshot"),
    (["--set", "method=OL-mean", "--trials", "0"], "--trials=0 is out of range: must be >= 1"),
    (["--set", "method=OL-mean", "--methods", "NK"], "--methods does not apply to nshot --search optuna"),
    (["--set", "method=OL-mean", "--set", "colour=red"], "unknown --set key 'colour' for nshot --search optuna"),
    (["--set", "method=OL-mean", "--set", "steps=many"], "bad value for steps: 'many' is not int"),
    (["--set", "method=OL-mean", "--study", "transfer"], "--study does not apply to nshot --search optuna"),
]


@pytest.mark.parametrize("extra, message", CASES, ids=[c[1][:40] for c in CASES])
def test_bad_nshot_searches_are_one_line_errors(cli, tmp_path, extra, message):
    before = set(os.listdir(tmp_path))
    result = cli("run", "nshot", "--profile", "smoke", "--search", "optuna", *extra)
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], result.stderr
    assert "Traceback" not in result.output
    assert set(os.listdir(tmp_path)) == before


def test_an_nshot_search_needs_classes_for_its_inner_split(cli, tmp_path):
    import numpy as np

    rng = np.random.default_rng(0)
    path = tmp_path / "thirteen.npz"
    np.savez(
        path,
        X=rng.random((13 * 5, 64, 4, 4), dtype=np.float32),
        y=np.repeat(np.arange(13), 5),
        classes=np.array([f"m{i}" for i in range(13)]),
    )
    before = set(os.listdir(tmp_path))
    result = cli("run", "nshot", "--profile", "smoke", "--search", "optuna", "--set", "method=OL", "--data", str(path))
    assert result.exit_code == 2, result.output
    assert result.stderr.strip() == (
        "error: the data has 13 classes; an nshot search needs at least 14 "
        "(6 task, 6 inner-validation, 2 inner-knowledge)"
    )
    assert set(os.listdir(tmp_path)) == before
