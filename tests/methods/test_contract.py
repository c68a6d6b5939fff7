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


def test_siamese_without_twin_is_an_input_error(fresh_knowledge, tiny_episode):
    sx, sy, _, _ = tiny_episode
    method = create_method("Siamese", dataclasses.replace(fresh_knowledge, siamese=None))
    with pytest.raises(InputError, match="Siamese"):
        method.fit(sx, sy)


def test_memoised_features_are_reused(fresh_knowledge, tiny_episode):
    sx, sy, qx, _ = tiny_episode
    for name in ("NN", "OL", "ProtoNet"):
        m = create_method(name, fresh_knowledge)
        m.fit(sx, sy)
        m.predict(qx)
    embeds = [k for k in fresh_knowledge.cache if k[0] == "embed" and k[2] == "u"]
    assert len(embeds) == 2  # one support set, one query set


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


def test_a_tensor_is_hashed_once_and_again_after_an_in_place_change():
    import gc
    import hashlib

    from tactile_tune.methods import base

    x = torch.randn(7, 5)
    first = base.tensor_digest(x)
    h = hashlib.blake2b(repr(((7, 5), "torch.float32")).encode(), digest_size=12)
    h.update(x.numpy().tobytes())
    assert first == h.hexdigest()  # the same key as before the digests were remembered
    assert base.tensor_digest(x.clone()) == first  # the key is the content, not the object
    x.mul_(2)  # an in-place change must not return the remembered digest
    assert base.tensor_digest(x) != first
    assert base.tensor_digest(x) == base.tensor_digest(x.clone())
    ids = {id(x)}
    del x
    gc.collect()
    assert not ids & set(base._DIGESTS)  # forgotten with the tensor


def test_rows_of_keys_the_rows_by_their_parent_and_indices():
    from tactile_tune.methods import base

    x = torch.randn(9, 4)
    a = base.rows_of(x, torch.tensor([2, 5]))
    assert torch.equal(a, x[torch.tensor([2, 5])])
    assert base.tensor_digest(a) == base.tensor_digest(base.rows_of(x, torch.tensor([2, 5])))
    assert base.tensor_digest(a) != base.tensor_digest(base.rows_of(x, torch.tensor([5, 2])))
    assert base.tensor_digest(a) != base.tensor_digest(base.rows_of(x * 2, torch.tensor([2, 5])))
    assert base.tensor_digest(a) != base.tensor_digest(base.rows_of(x, torch.tensor([[2, 5]])))
    with pytest.raises(ValueError, match="integer row indices"):
        base.rows_of(x, torch.ones(9, dtype=torch.bool))  # a mask is not a list of rows
    derived = base.tensor_digest(a)
    a.add_(1)  # changed in place: the key falls back to the content hash of the new values
    assert base.tensor_digest(a) != derived
    assert base.tensor_digest(a) == base.tensor_digest(a.clone())
