from __future__ import annotations

import pytest
import torch

from tactile_tune.models.registry import create_model, model_names
from tactile_tune.models.tactnet import TactNet2, tactnet2


@pytest.mark.parametrize("feature_dim", [64, 16])
def test_shapes(feature_dim):
    net = tactnet2(n_classes=30, feature_dim=feature_dim).eval()
    x = torch.randn(3, 1000, 4, 4)
    u = net.embed(x)
    assert u.shape == (3, feature_dim) and bool((u >= 0).all())  # u is after the FCL's ReLU
    assert net(x).shape == (3, 30)
    assert net.forward_features(x).shape == (3, net.pooled_dim)
    assert net.ol.weight.shape == (30, feature_dim)


def test_parts_the_fine_tuning_methods_need():
    net = tactnet2(6).eval()
    # ``features`` is the CNN the forward pass runs on the AC part: its (B, 128) band energies
    # are the first columns of the pooled features, the static map the other 16.
    x = torch.randn(2, 200, 4, 4) + 5.0
    ac = x.reshape(2, 200, 16).transpose(1, 2)
    ac = ac - ac.mean(dim=2, keepdim=True)
    with torch.no_grad():
        dynamic = net.features(ac)
        pooled = net.forward_features(x)
    assert dynamic.shape == (2, net.pooled_dim - net.n_taxels)
    torch.testing.assert_close(pooled[:, : dynamic.shape[1]], dynamic, rtol=0, atol=0)
    assert isinstance(net.fcl[0], torch.nn.Linear) and isinstance(net.fcl[1], torch.nn.ReLU)
    assert isinstance(net.ol, torch.nn.Linear)
    assert sum(p.numel() for p in net.parameters()) < 200_000


def test_other_lengths_and_flat_taxels():
    net = tactnet2(5).eval()
    assert net(torch.randn(2, 128, 4, 4)).shape == (2, 5)
    assert net(torch.randn(2, 1000, 16)).shape == (2, 5)


def test_backward():
    net = tactnet2(4)
    net(torch.randn(2, 1000, 4, 4)).sum().backward()
    assert all(p.grad is not None for p in net.parameters())


def test_registered_as_nshot():
    assert "tactnet2" in model_names("nshot")
    assert isinstance(create_model("tactnet2", n_classes=6), TactNet2)
