"""MLflow 3's way, read as a user reads it: one smoke arch sweep, then its logged models,
datasets and registered models through MLflow's public API, and docs/models.md's snippet."""

import json
import re
from pathlib import Path

import mlflow
from mlflow.tracking import MlflowClient

DOC = Path(__file__).resolve().parents[2] / "docs" / "models.md"
NETWORKS = {"resnet10_v1", "resnet18", "resnet50"}


def _snippet(title: str) -> str:
    """The first ```python block after the section ``title`` of docs/models.md."""
    text = DOC.read_text()
    return re.search(r"```python\n(.*?)```", text[text.index(title) :], re.S).group(1)


# The three networks the paper compares, one seed each, one frame and one epoch: the smoke
# profile's own arch study runs two networks only.
SPACE = """trainable: glove
name: arch
profile: smoke
repeats: 1
fixed: {epochs: 1, n_frames: 1}
grid:
  arch: [resnet10_v1, resnet18, resnet50]
"""


def test_arch_sweep_models_datasets_and_registry(cli, ray_address, tmp_path, capsys):
    (tmp_path / "arch.yaml").write_text(SPACE)
    result = cli("run", str(tmp_path / "arch.yaml"), "--name", "glove_grid-arch-smoke")
    assert result.exit_code == 0, result.output
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    mlflow.set_tracking_uri(uri)
    client = MlflowClient(uri)
    exp = client.get_experiment_by_name("glove_grid").experiment_id
    kids = [r for r in client.search_runs([exp]) if r.data.tags.get("tactile_tune.role") == "trial"]
    assert {r.data.params["arch"] for r in kids} == NETWORKS

    # The logged models rank the three networks by their linked test metric.
    models = mlflow.search_logged_models(
        experiment_ids=[exp], order_by=[{"field_name": "metrics.test_top1", "ascending": False}], output_format="list"
    )
    assert len(models) == len(kids) and {m.model_type for m in models} == NETWORKS
    tops = [
        next(
            x.value
            for x in m.metrics
            if x.key == "test_top1" and x.step == max(y.step for y in m.metrics if y.key == "test_top1")
        )
        for m in models
    ]
    assert tops == sorted(tops, reverse=True)
    for m in models:
        assert str(m.status) == "READY"
        assert m.params["arch"] == m.model_type and m.params["n_frames"] == "1"
        assert m.tags["tactile_tune.sweep"] == "glove_grid-arch-smoke" and m.tags["tactile_tune.study"] == "arch"
        assert m.tags["tactile_tune.data"] == "synthetic" and "tactile_tune.repeat" in m.tags
        linked = {x.key: x for x in m.metrics}
        assert linked["test_top1"].dataset_name == "glove-synthetic-test"
        assert linked["val_top1"].dataset_name == "glove-synthetic-val"
        assert linked["train_loss"].dataset_name == "glove-synthetic-train"

    # Each run's inputs: the three partitions, with context, digest (the data's fingerprint), source.
    run = client.get_run(kids[0].info.run_id)
    inputs = {
        next(t.value for t in d.tags if t.key == "mlflow.data.context"): d.dataset for d in run.inputs.dataset_inputs
    }
    assert set(inputs) == {"training", "validation", "test"}
    assert len({d.digest for d in inputs.values()}) == 1
    source = json.loads(inputs["training"].source)
    assert source["synthetic"]["generator"] == "glove_synth" and source["synthetic"]["seed"] == 0
    assert json.loads(inputs["test"].profile)["rows"] > 0
    assert set(run.data.metrics) >= {"system/cpu_percent", "system/rss_mb"}
    fitted = client.download_artifacts(run.info.run_id, "kmeans/fitted_on.json", str(tmp_path))
    assert {v["dataset"] for v in json.loads(Path(fitted).read_text()).values()} == {
        "glove-synthetic-val",
        "glove-synthetic-test",
    }

    # One registered model per network, alias best on the best validation top-1.
    for net in NETWORKS:
        name = f"tactile-tune.glove_grid.synthetic.{net}"
        version = client.get_model_version_by_alias(name, "best")
        mine = [r for r in kids if r.data.params["arch"] == net]
        best = max(mine, key=lambda r: r.data.metrics["val_top1"])
        assert version.run_id == best.info.run_id
        assert version.source == f"models:/{best.data.tags['tactile_tune.model_id']}"
        assert version.tags["tactile_tune.selected_on"] == "val_top1" and "test_top1" in version.tags
    # The report names each network's best model.
    report = client.download_artifacts(
        next(r for r in client.search_runs([exp]) if r.data.tags.get("tactile_tune.role") == "sweep").info.run_id,
        "report/report.md",
        str(tmp_path),
    )
    assert "Best logged model of each network" in Path(report).read_text()

    # The docs' snippet loads models:/NAME@best and runs it on a frame.
    exec(compile(_snippet("## Load the best model"), str(DOC), "exec"), {})
    assert re.search(r"tensor\(\[\d+\]\)", capsys.readouterr().out)

    # Registering again (a resumed sweep's end) adds no version.
    from tactile_tune.tracking.registry import register_best

    parent = next(r for r in client.search_runs([exp]) if r.data.tags.get("tactile_tune.role") == "sweep")
    before = {
        net: len(client.search_model_versions(f"name = 'tactile-tune.glove_grid.synthetic.{net}'")) for net in NETWORKS
    }
    register_best(client, "glove_grid", exp, parent.info.run_id, "val_top1")
    after = {
        net: len(client.search_model_versions(f"name = 'tactile-tune.glove_grid.synthetic.{net}'")) for net in NETWORKS
    }
    assert before == after == dict.fromkeys(NETWORKS, 1)
