"""What every method inherits from methods/base.py: memoised frozen features and their content-hash keys."""

from __future__ import annotations

import pytest
import torch

from tactile_tune.methods import create_method


def test_memoised_features_are_reused(fresh_knowledge, tiny_episode):
    sx, sy, qx, _ = tiny_episode
    for name in ("NN", "OL", "ProtoNet"):
        m = create_method(name, fresh_knowledge)
        m.fit(sx, sy)
        m.predict(qx)
    embeds = [k for k in fresh_knowledge.cache if k[0] == "embed" and k[2] == "u"]
    assert len(embeds) == 2  # one support set, one query set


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
