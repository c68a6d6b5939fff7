"""The real CLI, end to end: a smoke sweep on the shared local Ray and a sqlite MLflow store."""

import json

import mlflow.pytorch
import numpy as np
import torch
from mlflow.tracking import MlflowClient

from tactile_tune.data.glove_synth import synthetic_dataset
from tactile_tune.frames import random_selection
from tactile_tune.glove_bundle import prepare_bundle
from tactile_tune.reports.glove_tables import METRICS


def test_glove_smoke_sweep_records_everything(glove_record, tmp_path):
    # The session's record (tests/e2e/conftest.py): the smoke nframes study, 2 repeats, named
    # nframes (the default name, glove_grid-<study>-smoke, is checked by the real-format test below).
    output = glove_record.outputs["nframes"]
    assert "4 of 4 trials finished" in output
    assert "Browse the runs: tactile-tune ui" in output
    assert "Report: tactile-tune report glove_grid --sweep nframes" in output

    client = MlflowClient(glove_record.uri)
    mlflow.set_tracking_uri(glove_record.uri)  # models:/ URIs resolve in the global store
    exp = client.get_experiment_by_name("glove_grid")
    runs = client.search_runs([exp.experiment_id], "tags.`tactile_tune.sweep` = 'nframes'")
    parents = [r for r in runs if r.data.tags.get("tactile_tune.role") == "sweep"]
    kids = [r for r in runs if r.data.tags.get("tactile_tune.role") == "trial"]
    assert len(parents) == 1 and len(kids) == 4
    cache = glove_record.path / ".tactile_tune"  # the sweep's own data and partitions, rebuilt
    bundle = prepare_bundle(
        synthetic_dataset(cache / "data", profile="smoke"),
        "by_recording",
        {1, 2},
        0,
        {"val": None, "test": None},
        cache,
    )
    parent = parents[0]
    assert parent.info.run_name == "nframes"
    assert parent.info.status == "FINISHED"
    tags = parent.data.tags
    assert (tags["tactile_tune.sweep"], tags["tactile_tune.data"], tags["tactile_tune.profile"]) == (
        "nframes",
        "synthetic",
        "smoke",
    )
    assert tags["tactile_tune.coverage"] == "4 of 4 trials"

    keys = set()
    for kid in kids:
        t, p = kid.data.tags, kid.data.params
        assert kid.info.status == "FINISHED"
        assert t["mlflow.parentRunId"] == parent.info.run_id
        assert t["tactile_tune.study"] == "nframes" and t["tactile_tune.repeat"] in ("0", "1")
        assert t["tactile_tune.trial_id"] and t["tactile_tune.node"]
        keys.add(t["tactile_tune.trial_key"])
        assert p["arch"] == "resnet10_v1" and p["n_frames"] in ("1", "2")
        epochs = int(p["epochs"])
        for m in METRICS + ["train_loss"]:
            hist = client.get_metric_history(kid.info.run_id, m)
            assert sorted(h.step for h in hist) == list(range(1, epochs + 1)), m
            assert all(0.0 <= h.value <= 1.0 for h in hist) or m == "train_loss"
        lr = client.get_metric_history(kid.info.run_id, "lr")
        assert lr[0].value == float(p["lr"])  # epoch 1 runs at the base rate
        names = {a.path for a in client.list_artifacts(kid.info.run_id)}
        assert {"confusion_matrix.png", "confusion_matrix.json", "per_class.json", "kmeans"} <= names
        km = {a.path for a in client.list_artifacts(kid.info.run_id, "kmeans")}
        n = p["n_frames"]
        assert {f"kmeans/val_N{n}.npz", f"kmeans/test_N{n}.npz", f"kmeans/test_N{n}.json"} <= km
        local = client.download_artifacts(kid.info.run_id, f"kmeans/test_N{n}.npz", str(tmp_path))
        with np.load(local, allow_pickle=False) as z:
            assert z["chosen"].shape[1] == int(n)
        cm = json.loads(open(client.download_artifacts(kid.info.run_id, "confusion_matrix.json", str(tmp_path))).read())
        assert len(cm["classes"]) == 27 and np.asarray(cm["matrix"]).sum() > 0
        models = client.search_logged_models([exp.experiment_id], filter_string=f"source_run_id = '{kid.info.run_id}'")
        assert len(models) == 1
        assert models[0].name == f"{p['arch']}-N{n}-" + kid.data.tags["tactile_tune.trial_key"].replace(
            "/", "-"
        ).replace("=", "-")
        net = mlflow.pytorch.load_model(models[0].model_uri)  # any batch, not only the example's
        assert net(torch.rand(1, int(n), 32, 32)).shape == (1, 27)
        assert net(torch.rand(7, int(n), 32, 32)).shape == (7, 27)
        # The whole test partition, drawn as the trial drew it (random frames, its seed): the
        # logged model scores it in fp32, the trial scored it in bf16 (auto on this CPU), which
        # flips about 0.2% of predictions (docs/benchmarks.md, "Precision"); 2 samples of slack.
        idx = random_selection(bundle.pools["test"], int(n), np.random.default_rng([int(p["seed"]), 7919]))
        with torch.no_grad():
            pred = net(torch.from_numpy(bundle.x[idx])).argmax(1).numpy()
        acc = float((pred == bundle.y[idx[:, 0]]).mean())
        assert abs(acc - kid.data.metrics["test_top1"]) <= 2 / len(idx) + 1e-9
    assert keys == {f"glove_grid/nframes/n_frames={n}/repeat={r}" for n in (1, 2) for r in (0, 1)}

    parent_art = {a.path for a in client.list_artifacts(parent.info.run_id, "report")}
    assert parent_art == {"report/report.md", "report/report.html", "report/tables", "report/images"}
    csv_text = open(client.download_artifacts(parent.info.run_id, "report/tables/glove_grid.csv", str(tmp_path))).read()
    header = csv_text.splitlines()[0].split(",")
    assert {"study", "value", "epoch", "n", "test_top1_mean", "test_top1_ci95"} <= set(header)
    assert len(csv_text.splitlines()) == 1 + 2
    plots = {a.path for a in client.list_artifacts(parent.info.run_id, "report/images")}
    assert plots == {
        "report/images/study_nframes.png",
        "report/images/random_vs_cluster.png",
        "report/images/best_confusion.png",
    }


def test_reusing_a_sweep_name_is_refused_then_overwrite_works(cli, ray_address, tmp_path):
    args = ["run", "glove_grid", "--profile", "smoke", "--study", "lr", "--set", "repeats=1", "--name", "again"]
    assert cli(*args).exit_code == 0
    second = cli(*args)
    assert second.exit_code == 2
    assert "a sweep named 'again' already exists" in second.output
    # In a script (no terminal to ask), --overwrite needs --yes; refused, nothing is discarded.
    unconfirmed = cli(*args, "--overwrite")
    assert unconfirmed.exit_code == 2
    assert unconfirmed.stderr.strip().splitlines() == [
        "error: --overwrite discards sweep 'again': 2 trial run(s) and the sweep's run, to MLflow's "
        f"trash; {tmp_path / 'ray_results' / 'again'}. In a script, add --yes to confirm"
    ]
    assert (tmp_path / "ray_results" / "again" / "tuner.pkl").is_file()
    assert cli(*args, "--overwrite", "--yes").exit_code == 0
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp = client.get_experiment_by_name("glove_grid")
    live = client.search_runs([exp.experiment_id], "tags.`tactile_tune.role` = 'sweep'")
    assert len(live) == 1  # the first sweep's runs were deleted, not left beside the new one

    # --overwrite deletes only state folders our marker proves are this sweep's: a folder
    # of the confirmation phase's name that is someone else's makes it refuse, untouched.
    theirs = tmp_path / "ray_results" / "again-best"
    theirs.mkdir()
    (theirs / "thesis.tex").write_text("not ours")
    refused = cli(*args, "--overwrite", "--yes")
    assert refused.exit_code == 2
    assert refused.stderr.strip().startswith("error: --overwrite would delete ") and "again-best" in refused.stderr
    assert (theirs / "thesis.tex").read_text() == "not ours"
    assert len(client.search_runs([exp.experiment_id], "tags.`tactile_tune.role` = 'sweep'")) == 1
    assert (tmp_path / "ray_results" / "again" / ".tactile-tune-sweep").is_file()


def test_a_real_format_file_is_tagged_with_its_name(cli, ray_address, tmp_path):
    from tactile_tune.data.glove_synth import generate

    path = tmp_path / "metadata.mat"
    generate(path, seed=3, frames_per_recording=24)  # the real STAG format, written here
    result = cli("run", "glove_grid", "--profile", "smoke", "--study", "lr", "--data", str(path))
    assert result.exit_code == 0, result.output
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp = client.get_experiment_by_name("glove_grid")
    runs = client.search_runs([exp.experiment_id])
    assert {r.data.tags["tactile_tune.data"] for r in runs} == {"metadata.mat"}
    parent = next(r for r in runs if r.data.tags["tactile_tune.role"] == "sweep")
    # No --name: the default, glove_grid-<study>-<profile> (the shared record's sweeps are named).
    assert parent.info.run_name == parent.data.tags["tactile_tune.sweep"] == "glove_grid-lr-smoke"
    assert "Report: tactile-tune report glove_grid --sweep glove_grid-lr-smoke" in result.output
    md = open(client.download_artifacts(parent.info.run_id, "report/report.md", str(tmp_path))).read()
    assert "Data: metadata.mat" in md and "SYNTHETIC" not in md


def test_a_crashing_trial_is_failed_and_the_sweep_goes_on(cli, ray_address, tmp_path):
    result = cli(
        "run",
        "glove_grid",
        "--profile",
        "smoke",
        "--study",
        "lr",
        "--set",
        "epochs=2",
        "--set",
        "fail_at_epoch=2",
        "--max-failures",
        "1",
    )
    assert result.exit_code == 1, result.output
    assert "0 of 2 trials finished, 2 failed." in result.output  # both ran: no fail-fast
    # Ray Tune retried each once from its epoch-1 checkpoint (a crash is not told apart
    # from a lost node), and the retry failed the same way.
    errors = sorted((tmp_path / "ray_results" / "glove_grid-lr-smoke").glob("trial_*/error.txt"))
    assert len(errors) == 2 and all("Failure # 2" in e.read_text() for e in errors)
    assert "FAILED glove_grid/lr/lr=0.1/repeat=0: RuntimeError: fault injected at epoch 2" in result.output
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp = client.get_experiment_by_name("glove_grid")
    kids = client.search_runs([exp.experiment_id], "tags.`tactile_tune.role` = 'trial'")
    assert len(kids) == 2
    for kid in kids:
        assert kid.info.status == "FAILED"
        assert kid.data.tags["tactile_tune.outcome"] == "crashed"
        assert "fault injected at epoch 2" in kid.data.tags["tactile_tune.error"]
        assert [m.step for m in client.get_metric_history(kid.info.run_id, "train_loss")] == [1]
