"""A disk that fills during a sweep: one line and the resume command, then a clean resume.

The disk is a real one: a small tmpfs mounted for the test (this needs root, as on the
project's machines and CI), holding the sweep's Ray Tune storage, MLflow store and
artifacts. The sweep runs as the real command in its own process.
"""

import os
import subprocess
import sys
from collections import Counter

import pytest
from mlflow.tracking import MlflowClient

ARGS = [
    "-m",
    "tactile_tune.cli",
    "run",
    "glove_grid",
    "--profile",
    "smoke",
    "--study",
    "lr",
    "--set",
    "repeats=1",
    "--set",
    "epochs=2",
    "--name",
    "full",
]


@pytest.fixture
def small_disk(tmp_path):
    disk = tmp_path / "disk"
    disk.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=14m", "tmpfs", str(disk)], capture_output=True, text=True
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def test_a_full_disk_stops_the_sweep_in_one_line_and_it_resumes(small_disk, ray_address, data_cache):
    (small_disk / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    cmd = [sys.executable, *ARGS, "--address", ray_address]
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true", "RAY_USAGE_STATS_ENABLED": "0"}  # as set now
    full = subprocess.run(cmd, cwd=small_disk, env=env, capture_output=True, text=True, timeout=400)
    said = full.stdout + full.stderr
    assert full.returncode == 1, said
    assert "Traceback" not in said, said
    errors = [ln for ln in said.splitlines() if ln.startswith(("error:", "warning:"))]
    assert len(errors) == 1 and errors[0].startswith("error: no space left on the disk ("), said
    assert full.stderr.rstrip().endswith("--resume") and "Resume with:" in full.stderr, said
    assert len(full.stderr.strip().splitlines()) == 3, full.stderr  # error, "Resume with:", command

    # More room, then the resume finishes the sweep: one child run per trial, each epoch once.
    subprocess.run(["mount", "-o", "remount,size=400m", str(small_disk)], check=True)
    again = subprocess.run([*cmd, "--resume"], cwd=small_disk, env=env, capture_output=True, text=True, timeout=400)
    assert again.returncode == 0, again.stdout + again.stderr
    client = MlflowClient(f"sqlite:///{small_disk / 'mlflow.db'}")
    exp = client.get_experiment_by_name("glove_grid")
    runs = client.search_runs([exp.experiment_id])
    kids = [r for r in runs if r.data.tags["tactile_tune.role"] == "trial"]
    assert Counter(k.data.tags["tactile_tune.trial_key"] for k in kids) == Counter(
        {f"glove_grid/lr/lr={lr}/repeat=0": 1 for lr in ("0.01", "0.1")}
    )
    for k in kids:
        assert k.info.status == "FINISHED"
        assert sorted(m.step for m in client.get_metric_history(k.info.run_id, "val_top1")) == [1, 2]
    parent = next(r for r in runs if r.data.tags["tactile_tune.role"] == "sweep")
    assert parent.info.status == "FINISHED" and parent.data.tags["tactile_tune.coverage"] == "2 of 2 trials"
