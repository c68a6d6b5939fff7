"""tracking/glove_artifacts.py on a real sqlite store: what a finished glove trial leaves in
its child run besides metrics, from a checkpoint folder written in the trainable's format."""

import json
from pathlib import Path
from types import SimpleNamespace

import mlflow
import numpy as np
import pytest
import torch
from mlflow.tracking import MlflowClient

from tactile_tune import checkpoints as ck
from tactile_tune.tracking.glove_artifacts import GloveArtifacts, glove_datasets, plot_confusion

CLASSES = ("a", "b", "c")
CFG = {
    "arch": "resnet10_v1",
    "lr": 0.1,
    "epochs": 1,
    "batch_size": 8,
    "dropout": 0.2,
    "n_frames": 1,
    "lr_period": 1000.0,
    "seed": 0,
    "key": "glove_grid/lr/lr=0.1/repeat=0",
}
PNG = b"\x89PNG\r\n\x1a\n"


def _datasets():
    ds = SimpleNamespace(fingerprint="f" * 16, x=np.zeros((40, 32, 32)), normalization="per-frame")
    pools = {p: SimpleNamespace(anchors=np.arange(n)) for p, n in (("train", 30), ("val", 6), ("test", 4))}
    return ds, SimpleNamespace(pools=pools, n_classes=len(CLASSES))


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    """One trial's artifacts logged by the hook: (client, run id, the cluster files)."""
    d = tmp_path_factory.mktemp("glove-artifacts")
    uri = f"sqlite:///{d / 'm.db'}"
    client = MlflowClient(uri)
    exp = client.create_experiment("glove_grid", artifact_location=(d / "mlruns").as_uri())
    run_id = client.create_run(exp).info.run_id
    ckpt = d / "ckpt"
    ckpt.mkdir()
    torch.manual_seed(0)
    model = ck.build_model(CFG, len(CLASSES))
    opt = torch.optim.SGD(model.parameters(), lr=0.1)
    ck.save_glove_state(ckpt, model, opt, torch.optim.lr_scheduler.StepLR(opt, 1), epoch=1)
    ck.write_glove_final(ckpt, np.array([[2, 0, 0], [1, 1, 0], [0, 0, 0]]), CLASSES)
    cache = d / "cache"
    cache.mkdir()
    files = []
    for name in ("val_N1.npz", "test_N1.npz"):
        np.savez(cache / name, chosen=np.zeros((3, 1), np.int64))
        files.append(cache / name)
    (cache / "test_N1.json").write_text("{}")
    files.append(cache / "test_N1.json")
    ds, bundle = _datasets()
    hook = GloveArtifacts(CLASSES, {1: files}, datasets=glove_datasets(ds, bundle, None, {"seed": 0}))
    # As the sweep's writer does: the run's logged model exists (PENDING) before the hook fills it.
    model_id = client.create_logged_model(exp, name=hook.model_name(CFG), source_run_id=run_id).model_id
    mlflow.set_tracking_uri(uri)  # the model goes through MLflow's fluent API
    try:
        hook(client, run_id, CFG, ckpt, model_id)
    finally:
        mlflow.set_tracking_uri(None)
    return client, run_id, hook, d


def test_the_cluster_files_are_logged_with_the_datasets_they_were_fitted_on(logged, tmp_path):
    client, run_id, _, _ = logged
    km = {a.path for a in client.list_artifacts(run_id, "kmeans")}
    assert km == {"kmeans/val_N1.npz", "kmeans/test_N1.npz", "kmeans/test_N1.json", "kmeans/fitted_on.json"}
    fitted = json.loads(Path(client.download_artifacts(run_id, "kmeans/fitted_on.json", str(tmp_path))).read_text())
    assert fitted == {
        "val_N1.npz": {"dataset": "glove-synthetic-val", "digest": "f" * 16, "context": "validation"},
        "test_N1.npz": {"dataset": "glove-synthetic-test", "digest": "f" * 16, "context": "test"},
        "test_N1.json": {"dataset": "glove-synthetic-test", "digest": "f" * 16, "context": "test"},
    }


def test_the_confusion_and_per_class_files_are_logged(logged, tmp_path):
    client, run_id, _, _ = logged
    names = {a.path for a in client.list_artifacts(run_id)}
    assert {"confusion_matrix.png", "confusion_matrix.json", "per_class.json"} <= names
    cm = json.loads(Path(client.download_artifacts(run_id, "confusion_matrix.json", str(tmp_path))).read_text())
    assert cm == {"classes": list(CLASSES), "matrix": [[2, 0, 0], [1, 1, 0], [0, 0, 0]]}
    per_class = json.loads(Path(client.download_artifacts(run_id, "per_class.json", str(tmp_path))).read_text())
    assert per_class == {"a": 1.0, "b": 0.5, "c": None}
    png = Path(client.download_artifacts(run_id, "confusion_matrix.png", str(tmp_path)))
    assert png.read_bytes()[:8] == PNG


def test_the_model_is_logged_under_its_trial_name_and_takes_any_batch(logged):
    client, run_id, _, _ = logged
    exp = client.get_run(run_id).info.experiment_id
    (model,) = client.search_logged_models([exp], filter_string=f"source_run_id = '{run_id}'")
    assert model.name == "resnet10_v1-N1-glove_grid-lr-lr-0-1-repeat-0"  # MLflow's characters only
    assert str(model.status) == "READY"
    mlflow.set_tracking_uri(client.tracking_uri)
    net = mlflow.pytorch.load_model(model.model_uri)
    for b in (1, 5):
        assert net(torch.rand(b, 1, 32, 32)).shape == (b, len(CLASSES))


def test_a_portable_hook_writes_out_the_files_it_carries(logged, tmp_path):
    """The ray:// case: the hook runs on the head, where the fitted files are not."""
    client, _, hook, d = logged
    portable = hook.portable()
    assert set(portable.contents) == {str(p) for p in hook.cluster_files[1]}
    gone = d / "cache-away"
    (d / "cache").rename(gone)  # what another machine sees: none of this machine's files
    try:
        run_id = client.create_run(client.get_experiment_by_name("glove_grid").experiment_id).info.run_id
        no_ckpt = tmp_path / "empty"
        no_ckpt.mkdir()
        with pytest.raises(FileNotFoundError):  # a checkpoint without a state file: no model to log
            portable(client, run_id, CFG, no_ckpt)
        km = {a.path for a in client.list_artifacts(run_id, "kmeans")}
        assert km == {"kmeans/val_N1.npz", "kmeans/test_N1.npz", "kmeans/test_N1.json", "kmeans/fitted_on.json"}
        local = client.download_artifacts(run_id, "kmeans/val_N1.npz", str(tmp_path))
        with np.load(local, allow_pickle=False) as z:
            assert z["chosen"].shape == (3, 1)
    finally:
        gone.rename(d / "cache")


def test_the_datasets_name_the_file_or_the_generator_and_count_anchors(tmp_path):
    ds, bundle = _datasets()
    synth = glove_datasets(ds, bundle, None, {"generator": "glove_synth", "seed": 3})
    assert [(x["name"], x["context"], x["profile"]["rows"], x["prefix"]) for x in synth] == [
        ("glove-synthetic-train", "training", 30, "train_"),
        ("glove-synthetic-val", "validation", 6, "val_"),
        ("glove-synthetic-test", "test", 4, "test_"),
    ]
    assert all(x["source"] == {"synthetic": {"generator": "glove_synth", "seed": 3}} for x in synth)
    real = glove_datasets(ds, bundle, tmp_path / "metadata.mat", None)
    assert [x["name"] for x in real] == ["glove-metadata-train", "glove-metadata-val", "glove-metadata-test"]
    assert real[0]["source"] == {"path": str((tmp_path / "metadata.mat").resolve())}
    assert real[0]["profile"] == {"rows": 30, "classes": 3, "frames": 40, "normalization": "per-frame"}


def test_a_confusion_plot_with_an_empty_row_is_drawn(tmp_path):
    plot_confusion(np.array([[1, 0], [0, 0]]), ("x", "y"), tmp_path / "cm.png", title="t")
    assert (tmp_path / "cm.png").read_bytes()[:8] == PNG
