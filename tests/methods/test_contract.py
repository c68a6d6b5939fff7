"""The contract every registered n-shot method must meet (optuna-style: one suite, all methods)."""

from __future__ import annotations

import copy
import dataclasses

import pytest
import torch

from tactile_tune.errors import InputError
from tactile_tune.methods import create_method, method_class, method_names

from .episodes import N_QUERY, N_WAY, easy_episode


@pytest.mark.parametrize("name", method_names())
def test_fits_and_scores(name, fresh_knowledge, tiny_episode):
    sx, sy, qx, _ = tiny_episode
    method = create_method(name, fresh_knowledge, seed=3)
    assert method.name == name
    method.fit(sx, sy)
    scores = method.predict(qx)
    assert scores.shape == (N_WAY * N_QUERY, N_WAY)
    assert torch.isfinite(scores).all()


@pytest.mark.parametrize("name", method_names())
def test_beats_chance_on_an_easy_episode(name, tiny_knowledge):
    """A method that ignored its support set (all-zero scores, say) would score chance here."""
    sx, sy, qx, qy = easy_episode()
    # Budgets a 3-way support set can be fitted in; the tiny context's are only enough to run.
    ctx = dataclasses.replace(tiny_knowledge, cache={}, epochs_finetune=30, nk_epochs=6)
    method = create_method(name, ctx, seed=3)
    method.fit(sx, sy)
    accuracy = float((method.predict(qx).argmax(dim=1) == qy).float().mean())
    assert accuracy >= 0.8, f"{name}: {accuracy:.2f} on an easy {N_WAY}-way episode (chance {1 / N_WAY:.2f})"


@pytest.mark.parametrize("name", method_names())
def test_deterministic_for_a_seed(name, tiny_knowledge, tiny_episode):
    sx, sy, qx, _ = tiny_episode
    out = []
    for _ in range(2):
        ctx = dataclasses.replace(tiny_knowledge, cache={})
        method = create_method(name, ctx, seed=5)
        method.fit(sx, sy)
        out.append(method.predict(qx))
    torch.testing.assert_close(out[0], out[1], rtol=0, atol=0)


@pytest.mark.parametrize("name", method_names())
def test_leaves_the_knowledge_model_untouched(name, fresh_knowledge, tiny_episode):
    sx, sy, qx, _ = tiny_episode
    before = copy.deepcopy(fresh_knowledge.model.state_dict())
    method = create_method(name, fresh_knowledge)
    method.fit(sx, sy)
    method.predict(qx)
    after = fresh_knowledge.model.state_dict()
    for k, v in before.items():
        assert torch.equal(v, after[k]), k


@pytest.mark.parametrize("name", method_names())
def test_rejects_unknown_hyperparameters(name, fresh_knowledge):
    with pytest.raises(InputError, match="unknown hyperparameter"):
        create_method(name, fresh_knowledge, not_a_knob=1)


def test_only_siamese_needs_the_twin():
    assert [n for n in method_names() if method_class(n).needs_siamese] == ["Siamese"]
