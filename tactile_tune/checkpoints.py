"""The checkpoint format of the trainables: what a trial writes, and what resume and tracking read.

A trial writes its state into the folder of a Ray Tune checkpoint; the trial reads it back to
resume, and the tracking callback reads the last one to log the model and the final files.
Both sides go through this module, so they cannot drift apart.  Every file is read with
``torch.load(weights_only=True)`` or ``np.load(allow_pickle=False)``: no pickle.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch

from tactile_tune.configs import GloveTrial
from tactile_tune.models.batchnorm import batchnorm_in_fp32
from tactile_tune.models.registry import create_model
from tactile_tune.models.tactnet import TactNet2, tactnet2

# glove: every epoch's state; the last checkpoint adds the test confusion and per-class accuracy.
STATE_FILE = "state.pt"
CONFUSION_FILE = "confusion.npy"
PER_CLASS_FILE = "per_class.json"
# nshot: the knowledge network (and Siamese twin) once trained; the last checkpoint adds the results.
KNOWLEDGE_FILE = "knowledge.pt"
ACCURACIES_FILE = "accuracies.csv"
TASK_FEATURES_FILE = "task_features.npz"
SPLIT_FILE = "split.json"


# -- glove -------------------------------------------------------------------------------------
def build_model(config: Mapping | GloveTrial, n_classes: int) -> torch.nn.Module:
    """The network of a glove trial's config (or its recorded wire dict), the one its
    checkpointed weights fit."""
    cfg = GloveTrial.read(config)
    extra = {"fusion": cfg.fusion} if "fusion" in cfg.given else {}  # only where a sweep set one
    model = create_model(cfg.arch, n_classes=n_classes, n_frames=cfg.n_frames, dropout=cfg.dropout, **extra)
    return batchnorm_in_fp32(model) if cfg.batchnorm == "fp32" else model


def save_glove_state(d: Path, model, opt, sched, epoch: int, scaler=None) -> None:
    """Model, optimiser, LR schedule and the epochs done; the fp16 loss scaler where there is one."""
    torch.save(
        {
            "model": model.state_dict(),
            "optim": opt.state_dict(),
            "sched": sched.state_dict(),
            "epoch": epoch,
            **({"scaler": scaler.state_dict()} if scaler is not None else {}),
        },
        Path(d) / STATE_FILE,
    )


def load_glove_state(d: Path, device="cpu") -> dict:
    return torch.load(Path(d) / STATE_FILE, map_location=device, weights_only=True)


def load_glove_model(d: Path, cfg: dict, n_classes: int) -> torch.nn.Module:
    """The trained network of a glove checkpoint, on the CPU."""
    model = build_model(cfg, n_classes)
    model.load_state_dict(load_glove_state(d)["model"])
    return model


def write_glove_final(d: Path, confusion: np.ndarray, classes: tuple[str, ...]) -> None:
    """The last epoch's extra files: the test confusion matrix and per-class accuracy."""
    d = Path(d)
    np.save(d / CONFUSION_FILE, confusion)
    totals = confusion.sum(1)
    per_class = {c: (float(confusion[i, i] / totals[i]) if totals[i] else None) for i, c in enumerate(classes)}
    (d / PER_CLASS_FILE).write_text(json.dumps(per_class, indent=1))


# -- nshot -------------------------------------------------------------------------------------
def save_knowledge(d: Path, model: TactNet2, siamese: TactNet2 | None) -> None:
    """The split's knowledge network and, where one was trained, its Siamese twin."""
    torch.save(
        {"model": model.state_dict(), "siamese": siamese.state_dict() if siamese is not None else None},
        Path(d) / KNOWLEDGE_FILE,
    )


def load_knowledge(d: Path, device="cpu") -> dict:
    """``{"model": state_dict, "siamese": state_dict or None}``."""
    return torch.load(Path(d) / KNOWLEDGE_FILE, map_location=device, weights_only=True)


def knowledge_net(weights: dict, feature_dim: int) -> TactNet2:
    """A TactNet-II with ``weights`` loaded, as wide as their output layer."""
    net = tactnet2(weights["ol.weight"].shape[0], feature_dim=feature_dim)
    net.load_state_dict(weights)
    return net
