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
from tactile_tune.tracking.model_logging import log_torch_model, model_name  # noqa: E402


@dataclass(frozen=True)
class GloveArtifacts:
    """The artifact hook of glove trials.  Small and picklable: Ray Tune keeps it
    in the experiment state, so it must not hold the data."""

    classes: tuple[str, ...]
    cluster_files: dict[int, list[Path]]
    contents: dict[str, bytes] = field(default_factory=dict)  # path -> bytes, see portable()

    def portable(self) -> GloveArtifacts:
        """A copy that carries the cached K-means files themselves.

        For a hook that runs on another machine than the one that fitted them: a
        ``ray://`` sweep records from the cluster's head node.  About 0.5 MB per
        file, pickled once with the callbacks into Ray Tune's ``tuner.pkl``.
        """
        files = [p for paths in self.cluster_files.values() for p in paths]
        return replace(self, contents={str(p): p.read_bytes() for p in files})

    def __call__(self, client: MlflowClient, run_id: str, cfg: dict, ckpt_dir: Path) -> None:
        with tempfile.TemporaryDirectory() as d:
            for path in self.cluster_files.get(cfg["n_frames"], []):
                if str(path) in self.contents:  # carried along: write it out here first
                    (Path(d) / path.name).write_bytes(self.contents[str(path)])
                    path = Path(d) / path.name
                client.log_artifact(run_id, str(path), artifact_path="kmeans")
        if (ckpt_dir / CONFUSION_FILE).exists():
            cm = np.load(ckpt_dir / CONFUSION_FILE, allow_pickle=False)
            with tempfile.TemporaryDirectory() as d:
                png = Path(d) / "confusion_matrix.png"
                plot_confusion(cm, self.classes, png, title=cfg.get("run_name", ""))
                client.log_artifact(run_id, str(png))
            client.log_artifact(run_id, str(ckpt_dir / PER_CLASS_FILE))
            client.log_dict(run_id, {"classes": list(self.classes), "matrix": cm.tolist()}, "confusion_matrix.json")
        log_model(run_id, cfg, ckpt_dir, len(self.classes))


def log_model(run_id: str, cfg: dict, ckpt_dir: Path, n_classes: int) -> None:
    model = load_glove_model(ckpt_dir, cfg, n_classes)
    name = model_name(cfg["arch"], f"N{cfg['n_frames']}", cfg.get("key", run_id))
    log_torch_model(run_id, model, name, (cfg["n_frames"], 32, 32))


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
