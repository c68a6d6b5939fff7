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


# Eight values, so that the first pass is 24 trials, three rows of eight (a repeat of every value,
# then the next): a budget that ends anywhere in it leaves some comparison short of its three
# pairs, "not run: budget".  Any count from 1 to 23 trials shows that, so the test does not hang
# on the machine's speed (the smoke grid's claims, 12 trials of nframes and optimized, did: 40 s
# ran 10 on an idle machine, once 12, and 20 s under load ran none).
WIDE = """trainable: glove
name: wide
profile: smoke
fixed: {epochs: 8}
grid:
  lr: [0.1, 0.03, 0.01, 0.003, 0.001, 0.0003, 0.0001, 0.00003]
"""


def test_a_budget_the_first_pass_does_not_fit_stops_at_it_and_reports_what_did_not_run(
    tmp_path, ray_address, data_cache
):
    """60 s on one slot for 24 first-pass trials of 8 epochs (about 5 s each on an idle machine
    where 2 epochs took 1.5 s and 20 of them fit 40 s): the run says so before it
    starts, runs the first pass repeat by repeat, starts no trial after the budget, and reports
    the comparisons it did not reach; a resume of the ended race adds nothing."""
    (tmp_path / ".tactile_tune").symlink_to(data_cache, target_is_directory=True)
    (tmp_path / "wide.yaml").write_text(WIDE)
    db, name = tmp_path / "mlflow.db", "short"
    args = ["run", "wide.yaml", "--repeats", "auto", "--budget", "60s", "--max-concurrent", "1"]
    proc = _start(tmp_path, ray_address, name, command=(TACTILE_TUNE,), args=args)
    out = proc.communicate(timeout=300)[0]
    assert proc.returncode == 0, out
    assert "first pass: 24 trial(s)" in out and "on 1 slot(s): more than the budget of" in out, out
    assert "the racing ended: budget spent" in out, out
    client, parent, kids = _runs(db)
    assert 0 < len(kids) < 24 and sweep_progress(db)[0] == len(kids), len(kids)
    racing = _racing_json(client, parent)
    assert racing["end"] == "budget"
    reasons = Counter(s["reason"] for s in racing["stops"])
    assert reasons["not run: budget"] > 0 and "open" not in reasons, reasons
    # Repeat by repeat: every value's repeat r before any value's repeat r + 1.
    repeats = [int(k.data.tags["tactile_tune.trial_key"].split("repeat=")[1]) for k in kids]
    by_start = [r for _, r in sorted(zip([k.info.start_time for k in kids], repeats))]
    assert by_start == sorted(by_start) and Counter(by_start)[0] == min(8, len(kids)), by_start
    # Every trial was chosen within the budget, with its predicted cost left (Ray may start it
    # later: on a loaded machine a worker's cold start took over a minute).
    left = racing["chosen_left_s"]
    assert left.keys() == {k.data.tags["tactile_tune.trial_key"] for k in kids}, left
    assert all(0 < s <= 60 for s in left.values()), left
    # A race that has ended is not raced again: its verdicts spent the level at each last look.
    again = _start(tmp_path, ray_address, name, "--resume", command=(TACTILE_TUNE,), args=args)
    text = again.communicate(timeout=300)[0]
    assert again.returncode == 0 and "Traceback" not in text, text
    assert "ended (budget) and its verdicts are final: no repeats are added" in text, text
    client, parent, after = _runs(db)
    assert len(after) == len(kids) and _racing_json(client, parent) == racing  # its record as its end wrote it
