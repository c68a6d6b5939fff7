"""The concept-learning regulariser (Bauer et al. 2017) against hand computations."""

from __future__ import annotations

import math

import pytest
import torch

from tactile_tune.methods import concept_penalty, ol_prior


def test_penalty_by_hand():
    W = torch.tensor([[1.0, 2.0], [3.0, 4.0]])
    m = torch.tensor([1.0, 1.0])
    # ||(0, 1)||^2 + ||(2, 3)||^2 = 1 + 13 = 14, times s = 0.5
    assert float(concept_penalty(W, m, 0.5)) == pytest.approx(7.0)
    # centre 0: 1 + 4 + 9 + 16 = 30
    assert float(concept_penalty(W, 0.0, 2.0)) == pytest.approx(60.0)


def test_penalty_gradient_pulls_to_the_centre():
    W = torch.tensor([[1.0, 2.0], [3.0, 4.0]], requires_grad=True)
    m = torch.tensor([1.0, 1.0])
    concept_penalty(W, m, 0.5).backward()
    torch.testing.assert_close(W.grad, 2 * 0.5 * (W.detach() - m))


def test_prior_by_hand():
    W = torch.tensor([[1.0, 0.0], [3.0, 2.0]])  # C~ = 2, F = 2
    mu, sigma2, s = ol_prior(W)
    torch.testing.assert_close(mu, torch.tensor([2.0, 1.0]))
    # deviations (-1, -1) and (1, 1): (1/2) * sum_c (1/2) * 2 = 1
    assert sigma2 == pytest.approx(1.0)
    assert s == pytest.approx(0.5)


def test_prior_matches_the_formula_on_random_weights():
    W = torch.randn(30, 8, generator=torch.Generator().manual_seed(0))
    mu, sigma2, s = ol_prior(W)
    expected = sum(float(((w - W.mean(0)) ** 2).sum()) / 8 for w in W) / 30
    assert sigma2 == pytest.approx(expected, rel=1e-6)
    assert s == pytest.approx(1 / (2 * expected), rel=1e-6)
    assert math.isfinite(s)
