"""What a finished glove trial leaves in its child run besides metrics:
the model, the K-means cluster artifacts, and the test confusion matrix."""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mlflow.tracking import MlflowClient  # noqa: E402

from tactile_tune.checkpoints import CONFUSION_FILE, PER_CLASS_FILE, load_glove_model  # noqa: E402
from tactile_tune.tracking.datasets import describe  # noqa: E402
from tactile_tune.tracking.model_logging import log_torch_model, model_name  # noqa: E402


@dataclass(frozen=True)
class GloveArtifacts:
    """The artifact hook of glove trials.  Small and picklable: Ray Tune keeps it
    in the experiment state, so it must not hold the data."""

    classes: tuple[str, ...]
    cluster_files: dict[int, list[Path]]
    contents: dict[str, bytes] = field(default_factory=dict)  # path -> bytes, see portable()
    datasets: tuple[dict, ...] = ()  # the sweep's MLflow datasets (glove_datasets), logged by the callback

    def model_name(self, cfg: dict) -> str:
        """The logged model's name: network, N and trial key."""
        return model_name(cfg["arch"], f"N{cfg['n_frames']}", cfg["key"])

    def portable(self) -> GloveArtifacts:
        """A copy that carries the cached K-means files themselves.

        For a hook that runs on another machine than the one that fitted them: a
        ``ray://`` sweep records from the cluster's head node.  About 0.5 MB per
        file, pickled once with the callbacks into Ray Tune's ``tuner.pkl``.
        """
        files = [p for paths in self.cluster_files.values() for p in paths]
        return replace(self, contents={str(p): p.read_bytes() for p in files})

    def __call__(
        self, client: MlflowClient, run_id: str, cfg: dict, ckpt_dir: Path, model_id: str | None = None
    ) -> None:
        fitted_on = {}
        with tempfile.TemporaryDirectory() as d:
            for path in self.cluster_files.get(cfg["n_frames"], []):
                if str(path) in self.contents:  # carried along: write it out here first
                    (Path(d) / path.name).write_bytes(self.contents[str(path)])
                    path = Path(d) / path.name
                client.log_artifact(run_id, str(path), artifact_path="kmeans")
                part = path.stem.split("_N")[0]  # val_N4.npz -> val
                ds = next((x for x in self.datasets if x["prefix"] == f"{part}_"), None)
                if ds is not None:
                    fitted_on[path.name] = {"dataset": ds["name"], "digest": ds["digest"], "context": ds["context"]}
        if fitted_on:  # which MLflow dataset each K-means file was fitted on
            client.log_dict(run_id, fitted_on, "kmeans/fitted_on.json")
        if (ckpt_dir / CONFUSION_FILE).exists():
            cm = np.load(ckpt_dir / CONFUSION_FILE, allow_pickle=False)
            with tempfile.TemporaryDirectory() as d:
                png = Path(d) / "confusion_matrix.png"
                plot_confusion(cm, self.classes, png, title=cfg.get("run_name", ""))
                client.log_artifact(run_id, str(png))
            client.log_artifact(run_id, str(ckpt_dir / PER_CLASS_FILE))
            client.log_dict(run_id, {"classes": list(self.classes), "matrix": cm.tolist()}, "confusion_matrix.json")
        log_model(run_id, cfg, ckpt_dir, len(self.classes), model_id)


def log_model(run_id: str, cfg: dict, ckpt_dir: Path, n_classes: int, model_id: str | None = None) -> None:
    model = load_glove_model(ckpt_dir, cfg, n_classes)
    name = model_name(cfg["arch"], f"N{cfg['n_frames']}", cfg.get("key", run_id))
    log_torch_model(run_id, model, name, (cfg["n_frames"], 32, 32), model_id)


def glove_datasets(ds, bundle, data_file: Path | None, synth: dict | None) -> tuple[dict, ...]:
    """The glove sweep's three datasets: the training, validation and test partitions of one
    data set, each sized by its anchors (the samples a trial draws or scores).

    ``ds`` is the loaded ``GloveDataset``, ``bundle`` its ``GloveBundle``; ``data_file`` the
    real file (None: synthetic, described by ``synth``: generator, version, seed, size)."""
    source = {"path": str(Path(data_file).resolve())} if data_file is not None else {"synthetic": synth or {}}
    stem = "synthetic" if data_file is None else Path(data_file).stem
    parts = (("training", "train"), ("validation", "val"), ("test", "test"))
    return tuple(
        describe(
            f"glove-{stem}-{part}",
            context,
            ds.fingerprint,
            source,
            len(bundle.pools[part].anchors),
            {"classes": bundle.n_classes, "frames": int(len(ds.x)), "normalization": ds.normalization},
        )
        for context, part in parts
    )


def plot_confusion(cm: np.ndarray, classes, path: Path, title: str = "") -> None:
    fig, ax = plt.subplots(figsize=(9, 8))
    rows = cm.sum(1, keepdims=True)
    ax.imshow(np.divide(cm, rows, out=np.zeros(cm.shape), where=rows > 0), cmap="Blues", vmin=0, vmax=1)
    ax.set_xticks(range(len(classes)), classes, rotation=90, fontsize=7)
    ax.set_yticks(range(len(classes)), classes, fontsize=7)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(f"test confusion (row-normalised) {title}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
