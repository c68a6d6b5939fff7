"""The trainable of an nshot search: a method's knobs scored on knowledge-set episodes.

No task class is seen (``trials.inner_split``): the inner-knowledge
network is trained once, before the search, on the inner-knowledge classes
(:func:`inner_knowledge`, cached under the cache folder), and shipped to every
trial through the object store.  A trial builds the method with its knobs and
scores it on the same R episodes of the inner-validation classes as every other
trial (the same draws and method seeds: the knobs alone make the difference),
then reports ``val_acc`` (the mean over episodes and n) and ``val_acc_<n>shot``
once, at step 1.

The confirmation trials of the same sweep (study ``best``) are the protocol's
per-split trials, :func:`tactile_tune.trainables.nshot.train_nshot`.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import ray
import torch
from ray import tune

from tactile_tune.configs import NShotTrial
from tactile_tune.data.materials import MaterialDataset
from tactile_tune.files import atomic_write, make_dir
from tactile_tune.methods.base import KnowledgeContext
from tactile_tune.methods.knowledge import train_knowledge
from tactile_tune.models.tactnet import tactnet2
from tactile_tune.runtime import device_label, shared_tensor, trial_device
from tactile_tune.trainables.nshot import class_rows, evaluate, train_nshot
from tactile_tune.trials import INNER_METRIC, INNER_SEED, complete_spec, inner_split

CPU = torch.device("cpu")
_KNOWLEDGE_KEYS = ("split", "knowledge_epochs", "knowledge_lr", "l2", "feature_dim")


def is_search_trial(wire: dict) -> bool:
    return "searched" in wire


def train_nshot_search(
    config: dict, data: MaterialDataset, inner: dict | None = None, done: frozenset = frozenset()
) -> None:
    if not is_search_trial(config["trial"]):  # the confirmation phase: the real protocol
        return train_nshot(config, data, done)
    cfg = NShotTrial.from_wire(complete_spec(config["trial"], tune.get_context().get_trial_id()))
    if cfg.key in done:
        return
    device = trial_device(cfg.threads)
    metrics = score_knobs(cfg, data, inner, device)
    tune.report(
        {"epoch": 1, **metrics, "node": ray.get_runtime_context().get_node_id(), "device": device_label(device)}
    )


def score_knobs(cfg: NShotTrial, data: MaterialDataset, inner: dict, device: torch.device = CPU) -> dict[str, float]:
    """``val_acc`` and ``val_acc_<n>shot`` of ``cfg.method`` with its knobs, on the
    inner-validation episodes; the data of every other class is never read."""
    know, val = inner_split(len(data.classes), cfg.split)
    X = shared_tensor(data.X)
    kx, ky = class_rows(X, data.y, know)
    model = tactnet2(len(know), feature_dim=cfg.feature_dim)
    model.load_state_dict(inner)
    knowledge = KnowledgeContext(
        model=model.to(device).eval(),
        knowledge_x=kx,
        knowledge_y=torch.from_numpy(ky),
        device=device,
        seed=cfg.split,
        l2_default=cfg.l2,
        epochs_finetune=cfg.finetune_steps,
        nk_epochs=cfg.nk_epochs,
    )
    vx, vy = class_rows(X, data.y, val)
    method = cfg.method
    hp = cfg.knob_values()
    # The episodes: run_draws of the inner-validation classes, seeded by INNER_SEED, not the
    # trial's seed, so every trial is scored on the same draws with the same method seeds.
    _, metrics = evaluate(knowledge, vx, vy, cfg.but(seed=INNER_SEED, s_factors=[]), scored=[(method, method, hp)])
    per_n = {f"{INNER_METRIC}_{n}shot": metrics[f"acc_{method}_{n}shot"] for n in cfg.shots}
    return {INNER_METRIC: float(np.mean(list(per_n.values()))), **per_n}


def inner_knowledge(data: MaterialDataset, cfg: dict, cache_dir: Path) -> dict:
    """The inner-knowledge TactNet-II's state_dict: trained once, then read from the cache.

    ``cfg`` is the search's base (``Search.base``): the knowledge settings every trial shares.

    The cache file is keyed by the data's fingerprint and every knowledge setting, written
    atomically, and read with ``torch.load(weights_only=True)``; a damaged one is retrained.
    """
    know, val = inner_split(len(data.classes), cfg["split"])
    key = json.dumps([data.fingerprint, know, val, INNER_SEED, {k: cfg[k] for k in _KNOWLEDGE_KEYS}], default=str)
    path = Path(cache_dir) / "nshot_inner" / f"{hashlib.sha1(key.encode()).hexdigest()[:20]}.pt"
    if path.is_file():
        try:
            return torch.load(path, map_location="cpu", weights_only=True)
        except Exception:  # a damaged cache: train again below
            pass
    print(
        f"training the inner-knowledge network once: {len(know)} classes of split {cfg['split']}'s "
        f"knowledge set, {cfg['knowledge_epochs']} epochs",
        flush=True,
    )
    x, y = class_rows(shared_tensor(data.X), data.y, know)
    model = train_knowledge(
        x,
        torch.from_numpy(y),
        len(know),
        cfg["knowledge_epochs"],
        cfg["knowledge_lr"],
        cfg["l2"],
        cfg["split"],
        "cpu",
        feature_dim=cfg["feature_dim"],
    )
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    make_dir(path.parent)
    atomic_write(path, lambda fh: torch.save(state, fh))
    return state
