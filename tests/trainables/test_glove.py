"""The glove trainable on a hand-made bundle whose answers are known: scoring, precise BN, one epoch;
and its learning-rate schedule and the precision of records from before the option."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from tactile_tune.checkpoints import CONFUSION_FILE, PER_CLASS_FILE, load_glove_state
from tactile_tune.configs import GloveTrial
from tactile_tune.trainables.glove import evaluate, lr_factor, precise_bn, train_glove


class Oracle(nn.Module):
    """Logits that rank the classes by their distance to the first frame's mean: always right."""

    def __init__(self, n_classes: int):
        super().__init__()
        self.n = n_classes

    def forward(self, x):
        return -(x[:, 0].mean((1, 2))[:, None] - torch.arange(self.n)).abs()


class Constant(Oracle):
    """Ranks the classes 0, 1, 2, ... whatever the input."""

    def forward(self, x):
        return torch.arange(self.n, 0, -1, dtype=torch.float32).expand(len(x), self.n)


def _per_class(b) -> int:
    return len(b.pools["test"].anchors) // b.n_classes


CFG = GloveTrial.of(
    arch="resnet10_v1", lr=1e-3, epochs=1, batch_size=8, dropout=0.1, n_frames=2, lr_period=1000.0, seed=0
)


def test_a_network_that_is_always_right_scores_one_and_fills_the_confusion_diagonal(tiny_bundle):
    b = tiny_bundle()
    m = evaluate(Oracle(b.n_classes), b, torch.from_numpy(b.x), CFG, "cpu", keep_confusion=True)
    for part in ("val", "test"):
        for metric in ("top1", "top3", "cluster_top1", "cluster_top3"):
            assert m[f"{part}_{metric}"] == 1.0
    assert np.array_equal(m["_confusion"], np.diag([_per_class(b)] * b.n_classes))


def test_a_constant_network_scores_its_share_of_the_classes(tiny_bundle):
    b = tiny_bundle()
    m = evaluate(Constant(b.n_classes), b, torch.from_numpy(b.x), CFG, "cpu", keep_confusion=True)
    assert b.n_classes == 4  # so that top-3 is not everything
    assert m["val_top1"] == pytest.approx(1 / 4) and m["test_top3"] == pytest.approx(3 / 4)
    assert m["_confusion"][:, 0].tolist() == [_per_class(b)] * 4  # everything predicted as class 0


def test_only_the_asked_parts_are_scored_and_one_frame_copies_the_random_metrics(tiny_bundle):
    b = tiny_bundle(1)
    m = evaluate(
        Constant(b.n_classes),
        b,
        torch.from_numpy(b.x),
        CFG.but(n_frames=1),
        "cpu",
        keep_confusion=False,
        parts=("val",),
        cluster=True,
    )
    assert set(m) == {"val_top1", "val_top3", "val_cluster_top1", "val_cluster_top3"}
    assert m["val_cluster_top1"] == m["val_top1"]


class FramesBN(nn.Module):
    """A BatchNorm over the frames as channels, and a head with dropout (train mode must not matter)."""

    def __init__(self, n_frames: int):
        super().__init__()
        self.bn = nn.BatchNorm2d(n_frames, momentum=0.1)
        self.head = nn.Sequential(nn.Flatten(), nn.Dropout(0.5), nn.Linear(n_frames * 32 * 32, 4))

    def forward(self, x):
        return self.head(self.bn(x))


def test_precise_bn_sets_the_running_statistics_to_the_training_frames(tiny_bundle):
    b = tiny_bundle(1)
    net = FramesBN(1)
    net.bn.running_mean.fill_(5.0)
    net.bn.running_var.fill_(100.0)  # stale statistics, far from the data's
    # 256 samples cover all 16 training anchors, in one batch at N = 1: the exact statistics.
    precise_bn(net, b, torch.from_numpy(b.x), CFG.but(seed=3, n_frames=1, batch_size=64), 0, "cpu")
    train = torch.from_numpy(b.x[b.pools["train"].anchors])
    assert net.bn.running_mean.item() == pytest.approx(train.mean().item(), rel=1e-5)
    assert net.bn.running_var.item() == pytest.approx(train.var().item(), rel=1e-4)
    assert net.bn.momentum == 0.1  # restored for training


def test_train_glove_runs_an_epoch_and_checkpoints_it(tiny_bundle, ray_address, tmp_path):
    from ray import tune

    b = tiny_bundle(1)
    cfg = {
        "key": "glove_grid/test/x/repeat=0",
        "arch": "resnet10_v1",
        "lr": 1e-3,
        "epochs": 1,
        "batch_size": 8,
        "dropout": 0.1,
        "n_frames": 1,
        "lr_period": 1000.0,
        "precision": "fp32",
        "seed": 0,
        "threads": 1,
        "read_at": [1],
    }
    tuner = tune.Tuner(
        tune.with_resources(tune.with_parameters(train_glove, bundle=b), {"cpu": 1}),
        param_space={"trial": cfg},
        run_config=tune.RunConfig(name="glove", storage_path=str(tmp_path), verbose=0),
    )
    result = tuner.fit()[0]
    assert result.error is None
    m = result.metrics
    assert m["epoch"] == 1 and math.isfinite(m["train_loss"]) and m["lr"] == pytest.approx(1e-3)
    assert all(0.0 <= m[f"{p}_{k}"] <= 1.0 for p in ("val", "test") for k in ("top1", "top3", "cluster_top1"))
    with result.checkpoint.as_directory() as d:
        assert load_glove_state(d)["epoch"] == 1
        assert (Path(d) / CONFUSION_FILE).exists() and (Path(d) / PER_CLASS_FILE).exists()


def test_paper_schedule():
    assert lr_factor(0, 1000) == 1.0
    assert lr_factor(1000, 1000) == pytest.approx(0.1)
    assert lr_factor(100, 100) == pytest.approx(0.1)
    assert lr_factor(200, 100) == pytest.approx(0.01)
    assert lr_factor(30, 1000) == pytest.approx(math.exp(-30 * math.log(10) / 1000))


def test_records_from_before_the_option_ran_fp32_or_fp16():
    wire = {k: v for k, v in CFG.to_wire().items() if k != "precision"}
    assert GloveTrial.from_wire(wire).requested_precision() == "fp32"
    assert GloveTrial.from_wire({**wire, "amp": True}).requested_precision() == "fp16"
    assert GloveTrial.from_wire({**wire, "precision": "bf16", "amp": True}).requested_precision() == "bf16"
