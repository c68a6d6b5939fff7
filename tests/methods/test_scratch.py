"""NK (trained from scratch): its hyperparameter search reads the knowledge set only, once per episode shape."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from tactile_tune.methods import create_method, scratch
from tactile_tune.methods.scratch import epochs_for, steps_for


def test_nk_search_uses_knowledge_only_and_is_memoised(fresh_knowledge, tiny_episode):
    sx, sy, qx, _ = tiny_episode
    m = create_method("NK", fresh_knowledge)
    m.fit(sx, sy)
    keys = [k for k in fresh_knowledge.cache if k[0] == "NK-hparams"]
    # 6 samples, one batch an epoch: nk_steps = 0 leaves the epoch budget, nk_epochs steps.
    assert keys == [("NK-hparams", 3, 2, fresh_knowledge.nk_epochs, 16, 1)]
    chosen = fresh_knowledge.cache[keys[0]]
    # Corrupting the task data must not change the search's choice: it never sees it.
    m2 = create_method("NK", dataclasses.replace(fresh_knowledge, cache={}))
    m2.fit(sx * 0 + 1, sy)
    assert m2.chosen == chosen


def test_nk_explicit_hparams_skip_the_search(fresh_knowledge, tiny_episode):
    sx, sy, _, _ = tiny_episode
    m = create_method("NK", fresh_knowledge, lr=1e-3, epochs=1)
    m.fit(sx, sy)
    assert not [k for k in fresh_knowledge.cache if k[0] == "NK-hparams"]


@pytest.mark.parametrize(
    "n, steps, epochs",
    # The quick profile (nk_steps 160, nk_epochs 10, batch 16), 6-way: the step floor lifts small n,
    # the epoch floor large n.  The old budget gave n = 1 ten steps (5 at the half budget).
    [(1, 160, 160), (2, 160, 160), (5, 160, 80), (10, 160, 40), (20, 160, 20), (40, 160, 11), (80, 300, 10)],
)
def test_nk_steps_per_n(n, steps, epochs):
    assert steps_for(6 * n, 160, 10) == steps
    assert epochs_for(6 * n, steps) == epochs
    assert epochs_for(6 * n, steps) * -(-6 * n // 16) >= steps


def test_nk_search_trains_each_lr_at_the_step_budget(fresh_knowledge, tiny_episode, monkeypatch):
    sx, sy, _, _ = tiny_episode
    seen = []
    real = scratch.NoKnowledge._train

    def spy(self, x, y, n_way, lr, epochs, seed):
        seen.append((x.shape[0], lr, epochs))
        return real(self, x, y, n_way, lr, epochs, seed)

    monkeypatch.setattr(scratch.NoKnowledge, "_train", spy)
    k = dataclasses.replace(fresh_knowledge, cache={}, nk_steps=5, nk_epochs=1)
    m = create_method("NK", k)
    m.fit(sx, sy)
    # Three learning rates on one knowledge episode of 3 x 2 samples, then the fit: 5 steps each.
    assert [lr for _, lr, _ in seen[:3]] == list(scratch.LR_GRID) and len(seen) == 4
    assert {e for _, _, e in seen} == {5} and m.chosen["lr"] in scratch.LR_GRID
    assert all(x == 6 for x, _, _ in seen)


def test_nk_search_averages_each_lr_over_the_contexts_knowledge_episodes(fresh_knowledge, tiny_episode, monkeypatch):
    sx, sy, _, _ = tiny_episode
    seen = []
    real = scratch.NoKnowledge._train

    def spy(self, x, y, n_way, lr, epochs, seed):
        seen.append((x.clone(), lr, seed))
        return real(self, x, y, n_way, lr, epochs, seed)

    monkeypatch.setattr(scratch.NoKnowledge, "_train", spy)
    k = dataclasses.replace(fresh_knowledge, cache={}, nk_steps=2, nk_epochs=1, nk_search_episodes=3)
    m = create_method("NK", k)
    m.fit(sx, sy)
    search = seen[:-1]
    # Three learning rates, each on the same three knowledge episodes, then the one fit.
    assert len(search) == 3 * 3 and [lr for _, lr, _ in search] == [lr for lr in scratch.LR_GRID for _ in range(3)]
    supports = [x for x, _, _ in search[:3]]
    assert not torch.equal(supports[0], supports[1]) and not torch.equal(supports[1], supports[2])
    for i in range(3):  # every learning rate saw the same episode i
        assert all(torch.equal(search[3 * j + i][0], supports[i]) for j in range(3))
    assert [key[-1] for key in k.cache if key[0] == "NK-hparams"] == [3]
    # The method's own search_episodes overrides the context's.
    seen.clear()
    create_method("NK", dataclasses.replace(k, cache={}), search_episodes=2).fit(sx, sy)
    assert len(seen) == 3 * 2 + 1
