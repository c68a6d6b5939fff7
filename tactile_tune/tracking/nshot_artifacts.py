"""What a finished split leaves in its child run: the knowledge model (once per
split), every (method, n, run) accuracy, the split's classes and its task features."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from mlflow.tracking import MlflowClient

from tactile_tune.checkpoints import ACCURACIES_FILE, SPLIT_FILE, TASK_FEATURES_FILE, knowledge_net, load_knowledge
from tactile_tune.tracking.model_logging import log_torch_model, model_name


@dataclass(frozen=True)
class NShotArtifacts:
    """Picklable artifact hook of nshot trials (Ray Tune keeps it in its state)."""

    length: int  # samples per input, for the model's input example
    datasets: tuple[dict, ...] = ()  # the sweep's MLflow datasets (tracking/datasets.py), logged by the callback

    def model_name(self, cfg: dict) -> str:
        return model_name("tactnet2-knowledge", cfg["key"])

    def __call__(
        self, client: MlflowClient, run_id: str, cfg: dict, ckpt_dir: Path, model_id: str | None = None
    ) -> None:
        if not (ckpt_dir / ACCURACIES_FILE).exists():
            if model_id is not None:  # nothing trained to log: the pending model says so
                client.finalize_logged_model(model_id, "FAILED")
            return
        for name in (ACCURACIES_FILE, TASK_FEATURES_FILE, SPLIT_FILE):
            client.log_artifact(run_id, str(ckpt_dir / name))
        split = json.loads((ckpt_dir / SPLIT_FILE).read_text())
        client.set_tag(run_id, "tactile_tune.task_classes", ",".join(split["task_classes"]))
        model = knowledge_net(load_knowledge(ckpt_dir)["model"], cfg["feature_dim"])
        name = model_name("tactnet2-knowledge", cfg.get("key", run_id))
        log_torch_model(run_id, model, name, (self.length, 4, 4), model_id)
