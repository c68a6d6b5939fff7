"""The OL fit: a strong penalty pins the weights to its centre, a weak one fits the support.
OL-FCL: trained until its support loss stops falling, under a cap, with the knowledge net's dropout."""

from __future__ import annotations

import copy
import dataclasses

import torch
import torch.nn as nn
import torch.nn.functional as F

from tactile_tune.methods import create_method
from tactile_tune.methods.base import seeded
from tactile_tune.methods.output_layer import (
    FCL_CAP_FACTOR,
    FCL_CHECK_EVERY,
    FCL_WINDOW,
    fcl_objective,
    fit_output_layer,
)

from .episodes import N_WAY, easy_episode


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


# ---------------------------------------------------------------- OL-FCL trained to the end


def _olfcl_context(tiny_knowledge, **changes):
    return dataclasses.replace(tiny_knowledge, cache={}, **changes)


def _budget_fit(method, sx, sy, steps=100):
    """The OL-FCL of before its stopping rule: a fixed number of full-batch Adam steps, no dropout.

    Returns its support objective, measured as the new fit measures its own."""
    h = method._embed(sx, part="h")
    with seeded(method.seed):
        fcl = copy.deepcopy(method.knowledge.model.fcl).train()
        ol = nn.Linear(fcl[0].out_features, N_WAY)
        opt = torch.optim.Adam([*fcl.parameters(), *ol.parameters()], lr=1e-3, weight_decay=method.knowledge.l2_default)
        for _ in range(steps):
            loss = F.cross_entropy(ol(fcl(h)), sy)
            opt.zero_grad()
            loss.backward()
            opt.step()
    return fcl_objective(fcl, ol, h, sy, method.knowledge.l2_default)


def test_olfcl_stops_before_its_cap_below_the_old_budgets_loss(tiny_knowledge):
    sx, sy, _, _ = easy_episode()
    ctx = _olfcl_context(tiny_knowledge, epochs_finetune=100)  # quick's: a cap of 20,000 steps
    method = create_method("OL-FCL", ctx, seed=3)
    method.fit(sx, sy)
    cap = FCL_CAP_FACTOR * ctx.epochs_finetune
    assert not method.capped and method.steps_taken < cap
    assert method.steps_taken % FCL_CHECK_EVERY == 0 and method.steps_taken > FCL_WINDOW
    assert method.final_loss < _budget_fit(method, sx, sy, steps=100)
    # the log: step 0, then every check; the final loss is the last check's
    steps = [s for s, _ in method.loss_log]
    assert steps == list(range(0, method.steps_taken + 1, FCL_CHECK_EVERY))
    assert method.final_loss == method.loss_log[-1][1] < method.loss_log[0][1]


def test_olfcl_a_given_steps_is_the_cap(tiny_knowledge):
    sx, sy, _, _ = easy_episode()
    method = create_method("OL-FCL", _olfcl_context(tiny_knowledge), seed=3, steps=25)
    method.fit(sx, sy)
    assert method.capped and method.steps_taken == 25
    assert [s for s, _ in method.loss_log] == [0, 10, 20, 25]


def test_olfcl_trains_with_the_knowledge_dropout_and_predicts_without(tiny_knowledge):
    sx, sy, qx, _ = easy_episode()
    no_dropout = copy.deepcopy(tiny_knowledge.model)
    no_dropout.dropout.p = 0.0
    fits = {}
    for label, model in (("dropout", tiny_knowledge.model), ("none", no_dropout)):
        method = create_method("OL-FCL", _olfcl_context(tiny_knowledge, model=model), seed=3, steps=30)
        method.fit(sx, sy)
        fits[label] = method
    assert fits["dropout"].dropout.p == tiny_knowledge.model.dropout.p > 0
    # the same seed and initialisation: only the dropout masks tell the two fits apart
    assert not torch.equal(fits["dropout"].ol.weight, fits["none"].ol.weight)
    method = fits["dropout"]
    torch.manual_seed(1)
    first = method.predict(qx)
    torch.manual_seed(2)
    torch.testing.assert_close(method.predict(qx), first, rtol=0, atol=0)
    with torch.no_grad():  # the logits of the retrained FCL and OL on the features, no dropout
        h = method._embed(qx, part="h")
        torch.testing.assert_close(first, method.ol(method.fcl(h)), rtol=0, atol=0)
