"""--repeats auto on a real Ray and a real store: killed mid-race, resumed, every trial once;
a budget the first pass does not fit says so and reports what it did not run."""

import json
import signal
from collections import Counter

from mlflow.tracking import MlflowClient

from tests.e2e.helpers import interrupt_when, sweep_progress
from tests.e2e.test_resume import TACTILE_TUNE, _start

# lr 1e-4 against 1e-3 on the smoke data: a clear difference that three repeats cannot resolve
# under the sequential rule (it spends almost none of its 5% at the first look), so it races on.
SPACE = """trainable: glove
name: race
profile: smoke
fixed: {epochs: 3}
grid:
  lr: [0.001, 0.0001]
"""
FIRST_PASS = 6  # two values, three repeats


def _runs(db):
    client = MlflowClient(f"sqlite:///{db}")
    exp = client.get_experiment_by_name("glove_grid")
    runs = client.search_runs([exp.experiment_id])
    parent = next(r for r in runs if r.data.tags["tactile_tune.role"] == "sweep")
    return client, parent, [r for r in runs if r.data.tags["tactile_tune.role"] == "trial"]


def test_killed_mid_race_the_resume_races_on_and_records_every_trial_once(tmp_path, ray_address, data_cache):
    (tmp_path / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    (tmp_path / "race.yaml").write_text(SPACE)
    db, name = tmp_path / "mlflow.db", "race"
    args = ["run", "race.yaml", "--repeats", "auto", "--max-repeats", "6"]
    proc = _start(tmp_path, ray_address, name, command=(TACTILE_TUNE,), args=args)
    # Killed with the first pass recorded and a repeat the racing added mid-way.
    out = interrupt_when(
        proc, db, signal.SIGKILL, lambda fin, started, parent: fin >= FIRST_PASS and started > fin, timeout=300
    )
    assert "first pass: 6 trial(s)" in out, out
    client, _, kids = _runs(db)
    before = {k.info.run_id: k.info.end_time for k in kids if k.info.status == "FINISHED"}
    assert len(before) >= FIRST_PASS

    again = _start(tmp_path, ray_address, name, "--resume", command=(TACTILE_TUNE,), args=args)
    text = again.communicate(timeout=300)[0]
    assert again.returncode == 0, text
    assert "Traceback" not in text and "the racing ended: every comparison settled" in text, text
    assert "first pass: 0 trial(s)" in text, text  # rebuilt from the record: the first pass is done
    client, parent, kids = _runs(db)
    keys = Counter(k.data.tags["tactile_tune.trial_key"] for k in kids)
    assert set(keys.values()) == {1}, keys  # one child run per trial
    assert len(keys) > len(before)  # the resume went on racing
    assert all(k.info.status == "FINISHED" and k.data.tags["tactile_tune.outcome"] == "completed" for k in kids)
    for k in kids:  # what finished before the kill did not run again
        if k.info.run_id in before:
            assert k.info.end_time == before[k.info.run_id]
    # Repeats are added in order, both cells of a repeat: no gaps in either cell's repeats.
    for value in ("0.001", "0.0001"):
        reps = sorted(int(k.split("repeat=")[1]) for k in keys if f"lr={value}/" in k)
        assert reps == list(range(len(reps))) and len(reps) >= 4, keys
    racing = _racing_json(client, parent)
    assert racing["end"] == "done" and racing["n_max"] == 6
    (stop,) = racing["stops"]
    assert stop["reason"] in ("resolved", "futile", "max repeats") and stop["repeats"] >= 4, stop
    assert parent.data.tags["tactile_tune.racing"] == "done" and parent.info.status == "FINISHED"
    assert parent.data.tags["tactile_tune.trials"] == str(len(keys))
    with open(client.download_artifacts(parent.info.run_id, "report/report.md")) as f:
        report = f.read()
    assert f"{stop['repeats']} repeats, stopped: {stop['reason']}" in report  # the row says what it cost


def _racing_json(client, parent) -> dict:
    path = client.download_artifacts(parent.info.run_id, "racing.json")
    with open(path) as f:
        return json.load(f)


def test_a_budget_the_first_pass_does_not_fit_runs_the_headline_studies_first(tmp_path, ray_address, data_cache):
    """40 s on one slot for the smoke grid's 39 first-pass trials, each drawing 4 times the smoke
    profile's samples an epoch, so that they take minutes on an idle machine (at the profile's
    own 54 they took 35 s there and all fit) and a loaded one still starts some (under load 20 s
    went on the command's own start): the run says so before it starts, runs the studies one
    after another, the headline one first, starts no trial after the budget, and reports the
    studies it did not reach."""
    (tmp_path / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    db, name = tmp_path / "mlflow.db", "short"
    args = ["run", "glove_grid", "--profile", "smoke", "--repeats", "auto", "--budget", "40s", "--max-concurrent", "1"]
    args += ["--set", "samples_per_epoch=216"]
    proc = _start(tmp_path, ray_address, name, command=(TACTILE_TUNE,), args=args)
    out = proc.communicate(timeout=300)[0]
    assert proc.returncode == 0, out
    assert "first pass: 39 trial(s)" in out and "on 1 slot(s): more than the budget of" in out, out
    assert "the racing ended: budget spent" in out, out
    client, parent, kids = _runs(db)
    assert 0 < len(kids) < 39 and sweep_progress(db)[0] == len(kids)
    racing = _racing_json(client, parent)
    assert racing["end"] == "budget"
    reasons = {s["study"]: s["reason"] for s in racing["stops"]}
    assert "not run: budget" in reasons.values(), reasons
    # The headline study first, then each study's first pass whole, one study after another.
    studies = [
        k.data.tags["tactile_tune.trial_key"].split("/")[1] for k in sorted(kids, key=lambda k: k.info.start_time)
    ]
    blocks = [s for i, s in enumerate(studies) if i == 0 or s != studies[i - 1]]
    assert blocks[0] == "nframes" and len(blocks) == len(set(blocks)), studies
    # No trial started after the budget's end (the command started before its parent run did).
    assert max(k.info.start_time for k in kids) <= parent.info.start_time + 40_000
    # A race that has ended is not raced again: its verdicts spent the level at each last look.
    again = _start(tmp_path, ray_address, name, "--resume", command=(TACTILE_TUNE,), args=args)
    text = again.communicate(timeout=300)[0]
    assert again.returncode == 0 and "Traceback" not in text, text
    assert "ended (budget) and its verdicts are final: no repeats are added" in text, text
    client, parent, after = _runs(db)
    assert len(after) == len(kids) and _racing_json(client, parent) == racing  # its record as its end wrote it
