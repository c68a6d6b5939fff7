"""A tiny knowledge context shared by the method tests: short signals, few samples, 2 epochs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from tactile_tune.data.materials_synth import generate_materials
from tactile_tune.methods import KnowledgeContext, train_knowledge, train_siamese

from .episodes import LENGTH, N_KNOWLEDGE, N_QUERY, N_SHOT, N_WAY, one_thread


@pytest.fixture(autouse=True)
def _single_thread():
    with one_thread():
        yield


@pytest.fixture(scope="session")
def tiny_materials():
    return generate_materials(seed=1, samples_per_class=6, length=LENGTH)


@pytest.fixture(scope="session")
def tiny_knowledge(tiny_materials) -> KnowledgeContext:
    ds = tiny_materials
    mask = ds.y < N_KNOWLEDGE
    kx = torch.from_numpy(ds.X[mask])
    ky = torch.from_numpy(ds.y[mask])
    with one_thread():
        model = train_knowledge(kx, ky, N_KNOWLEDGE, epochs=2, lr=1e-3, l2=1e-4, seed=0, batch_size=16, feature_dim=16)
        siamese = train_siamese(kx, ky, epochs=1, pairs_per_epoch=32, margin=1.0, seed=0, batch_size=16, feature_dim=16)
    return KnowledgeContext(
        model=model,
        knowledge_x=kx,
        knowledge_y=ky,
        siamese=siamese,
        seed=0,
        l2_default=1e-4,
        epochs_finetune=10,
        nk_epochs=2,
    )


@pytest.fixture
def fresh_knowledge(tiny_knowledge):
    """The shared context with an empty cache, so memoisation cannot hide nondeterminism."""
    return dataclasses.replace(tiny_knowledge, cache={})


@pytest.fixture(scope="session")
def tiny_episode(tiny_materials):
    """A 3-way 2-shot episode from the classes the knowledge net never saw."""
    ds = tiny_materials
    sx, sy, qx, qy = [], [], [], []
    for new, c in enumerate(range(N_KNOWLEDGE, N_KNOWLEDGE + N_WAY)):
        idx = np.flatnonzero(ds.y == c)
        sx.append(ds.X[idx[:N_SHOT]])
        sy += [new] * N_SHOT
        qx.append(ds.X[idx[N_SHOT : N_SHOT + N_QUERY]])
        qy += [new] * N_QUERY
    return (
        torch.from_numpy(np.concatenate(sx)),
        torch.tensor(sy),
        torch.from_numpy(np.concatenate(qx)),
        torch.tensor(qy),
    )
