"""NK (trained from scratch): its hyperparameter search reads the knowledge set only, once per episode shape."""

from __future__ import annotations

import dataclasses

from tactile_tune.methods import create_method


def test_nk_search_uses_knowledge_only_and_is_memoised(fresh_knowledge, tiny_episode):
    sx, sy, qx, _ = tiny_episode
    m = create_method("NK", fresh_knowledge)
    m.fit(sx, sy)
    keys = [k for k in fresh_knowledge.cache if k[0] == "NK-hparams"]
    assert keys == [("NK-hparams", 3, 2, fresh_knowledge.nk_epochs)]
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
