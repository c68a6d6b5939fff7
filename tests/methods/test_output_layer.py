"""The OL fit: a strong penalty pins the weights to its centre, a weak one fits the support."""

from __future__ import annotations

import torch

from tactile_tune.methods.output_layer import fit_output_layer


def _toy_features():
    g = torch.Generator().manual_seed(0)
    u = torch.randn(6, 4, generator=g)
    y = torch.tensor([0, 0, 1, 1, 2, 2])
    return u, y


def test_strong_prior_pins_rows_to_the_centre():
    u, y = _toy_features()
    mu = torch.tensor([0.5, -1.0, 2.0, 0.0])
    W, _ = fit_output_layer(u, y, torch.zeros(3, 4), torch.zeros(3), mu, s=1e6, steps=50)
    torch.testing.assert_close(W, mu.expand(3, 4), atol=1e-4, rtol=0)
    W0, _ = fit_output_layer(u, y, torch.ones(3, 4), torch.zeros(3), 0.0, s=1e6, steps=50)
    torch.testing.assert_close(W0, torch.zeros(3, 4), atol=1e-4, rtol=0)


def test_weak_prior_fits_the_support():
    u, y = _toy_features()
    W, b = fit_output_layer(u, y, torch.zeros(3, 4), torch.zeros(3), 0.0, s=1e-3, steps=100)
    assert torch.equal((u @ W.T + b).argmax(1), y)
