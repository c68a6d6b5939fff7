"""The one precise-BN pass gives bit for bit the statistics of the two it replaced."""

from __future__ import annotations

import copy

import numpy as np
import torch
from torch import nn

from tactile_tune.configs import GloveTrial
from tactile_tune.frames import random_selection
from tactile_tune.methods.knowledge import _recalibrate
from tactile_tune.models.registry import create_model
from tactile_tune.models.tactnet import tactnet2
from tactile_tune.trainables.glove import precise_bn


def _bns(net):
    return [m for m in net.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]


@torch.no_grad()
def _old_precise_bn(model, bundle, x, cfg, epoch, device, samples=256):
    """trainables/glove.py:precise_bn before it called models.batchnorm."""
    bns = _bns(model)
    saved = [m.momentum for m in bns]
    for m in bns:
        m.reset_running_stats()
        m.momentum = None
    model.train()
    pools = bundle.pools["train"]
    rng = np.random.default_rng([cfg["seed"], epoch, 1])
    pos = rng.permutation(len(pools.anchors))[:samples]
    idx = random_selection(pools, cfg["n_frames"], rng, anchors=pos)
    for b in range(0, len(idx), cfg["batch_size"]):
        model(x[torch.from_numpy(idx[b : b + cfg["batch_size"]])].to(device))
    for m, mom in zip(bns, saved):
        m.momentum = mom


@torch.no_grad()
def _old_recalibrate_batchnorm(net, x, device, batch_size=256):
    """methods/knowledge.py:recalibrate_batchnorm before it called models.batchnorm."""
    bns = _bns(net)
    saved = [m.momentum for m in bns]
    for m in bns:
        m.reset_running_stats()
        m.momentum = None
    net.train()
    order = torch.randperm(x.shape[0], generator=torch.Generator().manual_seed(0))
    for i in range(0, x.shape[0], batch_size):
        net.forward_features(x[order[i : i + batch_size]].to(device))
    for m, mom in zip(bns, saved):
        m.momentum = mom
    net.eval()


def _same_statistics(a, b):
    for m, n in zip(_bns(a), _bns(b), strict=True):
        assert torch.equal(m.running_mean, n.running_mean) and torch.equal(m.running_var, n.running_var)
        assert m.num_batches_tracked == n.num_batches_tracked and m.momentum == n.momentum


def test_glove_precise_bn_is_the_old_pass(tiny_bundle):
    torch.manual_seed(0)
    b = tiny_bundle(2)
    x = torch.from_numpy(b.x)
    net = create_model("resnet10_v1", n_classes=4, n_frames=2, dropout=0.2)
    old, new = copy.deepcopy(net), copy.deepcopy(net)
    cfg = {"seed": 1, "n_frames": 2, "batch_size": 5}  # several batches, the last one short
    trial = GloveTrial.of(arch="resnet10_v1", lr=1e-3, epochs=3, dropout=0.2, lr_period=1e3, **cfg)
    torch.manual_seed(5)  # the same dropout masks in both passes: the network drops before a BatchNorm
    _old_precise_bn(old, b, x, cfg, 2, "cpu")
    torch.manual_seed(5)
    precise_bn(new, b, x, trial, 2, "cpu")
    _same_statistics(old, new)
    assert not torch.equal(_bns(new)[0].running_var, _bns(net)[0].running_var)  # it did recompute


def test_knowledge_recalibration_is_the_old_pass():
    torch.manual_seed(0)
    net = tactnet2(5, feature_dim=8)
    x = torch.randn(300, 128, 4, 4)  # more than one batch of 256 samples of 128 steps x 4 x 4 taxels
    old, new = copy.deepcopy(net), copy.deepcopy(net)
    torch.manual_seed(5)
    _old_recalibrate_batchnorm(old, x, torch.device("cpu"))
    torch.manual_seed(5)
    _recalibrate(new, x, torch.device("cpu"))
    _same_statistics(old, new)
    assert not new.training


def test_batchnorm_in_fp32_normalises_in_fp32_under_bf16_autocast():
    """The plain network's BatchNorm runs in bf16 under CPU autocast; converted, each one
    normalises the upcast input in fp32, and the weights and state dict are the same."""
    from tactile_tune.models.batchnorm import FP32BatchNorm2d, batchnorm_in_fp32
    from tactile_tune.models.registry import create_model

    torch.manual_seed(0)
    plain = create_model("resnet10_v1", n_classes=5, n_frames=3, dropout=0.0)
    converted = create_model("resnet10_v1", n_classes=5, n_frames=3, dropout=0.0)
    converted.load_state_dict(plain.state_dict())
    batchnorm_in_fp32(converted)
    assert converted.state_dict().keys() == plain.state_dict().keys()
    bns = [m for m in converted.modules() if isinstance(m, nn.BatchNorm2d)]
    assert bns and all(type(m) is FP32BatchNorm2d for m in bns)

    seen = {}
    for name, net in (("plain", plain), ("fp32", converted)):
        first_bn = next(m for m in net.modules() if isinstance(m, nn.BatchNorm2d))

        def hook(mod, inp, out, name=name):
            seen[name] = out.dtype  # returns None: the output is kept

        first_bn.register_forward_hook(hook)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            net(torch.rand(4, 3, 32, 32))
    assert seen == {"plain": torch.bfloat16, "fp32": torch.float32}

    bn = FP32BatchNorm2d(8).eval()
    x = torch.randn(2, 8, 4, 4).to(torch.bfloat16)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = bn(x)
    ref = nn.BatchNorm2d(8).eval()(x.float())
    assert out.dtype == torch.float32 and torch.equal(out, ref)
