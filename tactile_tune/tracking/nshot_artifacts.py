"""What a finished split leaves in its child run: the knowledge model (once per
split), every (method, n, run) accuracy, the split's classes and its task features."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import torch
from mlflow.tracking import MlflowClient

from tactile_tune.models.tactnet import tactnet2
from tactile_tune.tracking.model_logging import log_torch_model, model_name
from tactile_tune.trainables.nshot import KNOWLEDGE_FILE


@dataclass(frozen=True)
class NShotArtifacts:
    """Picklable artifact hook of nshot trials (Ray Tune keeps it in its state)."""

    length: int  # samples per input, for the model's input example

    def __call__(self, client: MlflowClient, run_id: str, cfg: dict, ckpt_dir: Path) -> None:
        if not (ckpt_dir / "accuracies.csv").exists():
            return
        for name in ("accuracies.csv", "task_features.npz", "split.json"):
            client.log_artifact(run_id, str(ckpt_dir / name))
        split = json.loads((ckpt_dir / "split.json").read_text())
        client.set_tag(run_id, "tactile_tune.task_classes", ",".join(split["task_classes"]))
        state = torch.load(ckpt_dir / KNOWLEDGE_FILE, map_location="cpu", weights_only=True)
        n_know = state["model"]["ol.weight"].shape[0]
        model = tactnet2(n_know, feature_dim=cfg["feature_dim"])
        model.load_state_dict(state["model"])
        log_torch_model(run_id, model, model_name("tactnet2-knowledge", cfg.get("key", run_id)),
                        (self.length, 4, 4))
